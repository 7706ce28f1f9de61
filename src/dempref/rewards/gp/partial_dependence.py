r"""What a learned reward says about one or two features: partial dependence with uncertainty.

For feature ``i`` on a grid of values ``g``, the partial dependence of sample ``m``
of the reward is either

- ``"median"``: :math:`f_m(x^{med}_{i \leftarrow g})`, the reward of a trajectory
  whose other features sit at their medians over the set, or
- ``"average"``: :math:`\frac1N \sum_n f_m(x^{(n)}_{i \leftarrow g})`, the reward
  averaged over the set's trajectories with feature ``i`` set to ``g``
  (Friedman's partial dependence).

A reward is learned only up to an additive constant (every answer and the
normalized demonstration likelihood compare rewards), so each sample's curve is
centred on its mean over the grid before the mean and the band over samples are
taken: the band shows what the data say about the shape, not the unidentified level.

References:
    Friedman, *Greedy function approximation: a gradient boosting machine*,
    Ann. Statist. 2001 (partial dependence).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from dempref.errors import InputError
from dempref.util._checks import as_float_array, check_choice, check_positive_int

METHODS = ("median", "average")
"""How the other features are set: at their medians, or averaged over the set."""

MAX_AVERAGED = 200
"""Trajectories (at most, evenly spaced) the ``"average"`` method sums over."""

RewardSamples = Callable[[np.ndarray], np.ndarray]
"""Trajectory features ``(N, d)`` -> rewards ``(M, N)`` under each belief sample."""


@dataclass(frozen=True)
class PartialDependence:
    """The learned reward along one or two features.

    Attributes:
        features: indices of the features, one or two.
        grid: grid values of each feature, ``(G,)`` each.
        mean: ``(G,)`` or ``(G1, G2)`` mean over samples of the centred curves.
        lower, upper: the same shape: the band's lower and upper quantiles.
        samples: ``(M, G)`` or ``(M, G1, G2)`` the centred curve of every sample.
    """

    features: tuple[int, ...]
    grid: tuple[np.ndarray, ...]
    mean: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    samples: np.ndarray


def partial_dependence(
    reward_samples: RewardSamples,
    trajectories: Any,
    features: int | tuple[int, ...],
    *,
    grid_size: int = 25,
    method: str = "median",
    band: tuple[float, float] = (0.05, 0.95),
) -> PartialDependence:
    """Partial dependence of a learned reward on one or two features, with a band.

    Args:
        reward_samples: features ``(N, d)`` -> rewards ``(M, N)``, e.g.
            :meth:`dempref.learner.Learner.reward_samples`.
        trajectories: ``(N, d)`` features of a trajectory set: the grid spans each
            feature's 2nd to 98th percentile there, and the other features come from it.
        features: one feature index, or two.
        grid_size: points of each feature's grid.
        method: ``"median"`` or ``"average"`` (see the module docstring).
        band: lower and upper quantiles over samples, in ``[0, 1]``.

    Returns:
        A :class:`PartialDependence`.
    """
    phi = as_float_array("trajectories", trajectories, ndim=2, shape_hint="(N, d)")
    chosen = (features,) if isinstance(features, int | np.integer) else tuple(features)
    if not 1 <= len(chosen) <= 2 or len(set(chosen)) != len(chosen):
        raise InputError(f"`features` must name one or two distinct features; got {features!r}.")
    for index in chosen:
        if not 0 <= int(index) < phi.shape[1]:
            raise InputError(
                f"feature index {index} is out of range 0 .. {phi.shape[1] - 1} of the "
                f"trajectories' d = {phi.shape[1]} features."
            )
    check_positive_int("grid_size", grid_size, minimum=2)
    check_choice("method", method, METHODS)
    low_q, high_q = band
    if not 0 <= low_q < high_q <= 1:
        raise InputError(f"`band` must be two quantiles 0 <= low < high <= 1; got {band!r}.")
    chosen = tuple(int(i) for i in chosen)
    grid = tuple(np.linspace(*np.percentile(phi[:, i], [2.0, 98.0]), grid_size) for i in chosen)
    mesh = np.stack([g.ravel() for g in np.meshgrid(*grid, indexing="ij")], axis=1)  # (P, k)
    if method == "median":
        points = np.tile(np.median(phi, axis=0), (len(mesh), 1))
        points[:, chosen] = mesh
        curves = np.asarray(reward_samples(points))  # (M, P)
    else:
        base = phi[np.linspace(0, len(phi) - 1, min(len(phi), MAX_AVERAGED)).astype(int)]
        points = np.repeat(base[None], len(mesh), axis=0)  # (P, B, d)
        points[:, :, chosen] = mesh[:, None, :]
        values = np.asarray(reward_samples(points.reshape(-1, phi.shape[1])))
        curves = values.reshape(len(values), len(mesh), len(base)).mean(axis=2)
    centred = curves - curves.mean(axis=1, keepdims=True)
    shape = tuple(len(g) for g in grid)
    lower, upper = np.quantile(centred, [low_q, high_q], axis=0)
    return PartialDependence(
        features=chosen,
        grid=grid,
        mean=centred.mean(axis=0).reshape(shape),
        lower=lower.reshape(shape),
        upper=upper.reshape(shape),
        samples=centred.reshape(len(centred), *shape),
    )
