"""The one randomness convention of dempref.

Every stochastic entry point takes a keyword ``rng``: a
:class:`numpy.random.Generator`, an integer seed, or ``None`` (fresh entropy).
It is normalized here, once; the global ``np.random`` state is never used.
"""

from __future__ import annotations

import numpy as np

from dempref.errors import InputError

RngLike = np.random.Generator | int | np.integer | None


def as_generator(rng: RngLike) -> np.random.Generator:
    """Return a Generator for ``rng`` (a Generator, an int seed, or None)."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None:
        return np.random.default_rng()
    if isinstance(rng, int | np.integer) and not isinstance(rng, bool):
        if rng < 0:
            raise InputError(f"`rng` seed must be a non-negative integer; got {rng}.")
        return np.random.default_rng(int(rng))
    raise InputError(
        "`rng` must be a numpy.random.Generator, an integer seed or None; "
        f"got {type(rng).__name__}."
    )


def unit_sphere(n: int, d: int, *, rng: RngLike = None) -> np.ndarray:
    """Draw ``n`` points uniformly on the unit sphere in R^d; shape ``(n, d)``."""
    points = as_generator(rng).standard_normal((n, d))
    return points / np.linalg.norm(points, axis=1, keepdims=True)


def unit_ball(n: int, d: int, *, rng: RngLike = None) -> np.ndarray:
    """Draw ``n`` points uniformly in the unit ball of R^d; shape ``(n, d)``."""
    generator = as_generator(rng)
    directions = unit_sphere(n, d, rng=generator)
    radii = generator.random(n) ** (1.0 / d)
    return directions * radii[:, None]
