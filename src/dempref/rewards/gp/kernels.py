r"""Stationary kernels of the Gaussian-process reward: exact values and spectral draws.

Every kernel is a function of the scaled distance :math:`r = \lVert (x - y) / \ell \rVert`
(lengthscales :math:`\ell`, one per feature or one for all) times the signal variance
:math:`\sigma^2`:

- ``rbf``: :math:`\exp(-r^2 / 2)`; spectral density :math:`N(0, I)`;
- ``matern32``: :math:`(1 + \sqrt3 r) \exp(-\sqrt3 r)`; Student t with 3 d.o.f.;
- ``matern52``: :math:`(1 + \sqrt5 r + 5 r^2 / 3) \exp(-\sqrt5 r)`; Student t with 5 d.o.f.

By Bochner's theorem a stationary kernel is the Fourier transform of a
probability density (its spectral density): :math:`k(x - y) = \sigma^2
E_\omega[\cos(\omega \cdot (x - y))]`. For the RBF kernel that density is a
standard normal; for the Matérn kernel of smoothness :math:`\nu` it is a
multivariate Student t with :math:`2\nu` degrees of freedom,
:math:`\omega = g \sqrt{2\nu / u}` with :math:`g \sim N(0, I)` and
:math:`u \sim \chi^2_{2\nu}` (frequencies at unit lengthscale; divide the
inputs by :math:`\ell`).

References:
    Rahimi, Recht, *Random Features for Large-Scale Kernel Machines*, NIPS 2007.
    Rasmussen, Williams, *Gaussian Processes for Machine Learning*, MIT Press 2006,
    sec. 4.2 (the Matérn class and its spectral density).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dempref.errors import InputError
from dempref.util._checks import as_float_array, check_choice
from dempref.util.seeding import RngLike, as_generator

KERNELS = ("rbf", "matern32", "matern52")
"""The kernels, by name."""

_NU = {"matern32": 1.5, "matern52": 2.5}


def kernel_of_distance(kernel: str, r: np.ndarray) -> np.ndarray:
    """``k(r) / sigma^2`` of scaled distances ``r >= 0`` (any shape, same shape out)."""
    check_choice("kernel", kernel, KERNELS)
    if kernel == "rbf":
        return np.exp(-0.5 * r**2)
    if kernel == "matern32":
        s = np.sqrt(3.0) * r
        return (1.0 + s) * np.exp(-s)
    s = np.sqrt(5.0) * r
    return (1.0 + s + s**2 / 3.0) * np.exp(-s)


def exact_kernel(
    kernel: str, x: Any, y: Any, *, lengthscale: Any = 1.0, signal: float = 1.0
) -> np.ndarray:
    """The kernel matrix ``K[i, j] = k(x_i, y_j)`` of inputs ``x`` ``(n, d)`` and ``y`` ``(m, d)``.

    ``lengthscale``: a number or ``(d,)``; ``signal``: the standard deviation ``sigma``.
    Returns ``(n, m)``.
    """
    a = as_float_array("x", x, ndim=2, shape_hint="(n, d)")
    b = as_float_array("y", y, ndim=2, shape_hint="(m, d)")
    if a.shape[1] != b.shape[1]:
        raise InputError(f"`x` and `y` need the same d; got {a.shape[1]} and {b.shape[1]}.")
    scale = check_lengthscale(lengthscale, a.shape[1])
    a, b = a / scale, b / scale
    squared = (a**2).sum(1)[:, None] + (b**2).sum(1)[None, :] - 2.0 * a @ b.T
    return signal**2 * kernel_of_distance(kernel, np.sqrt(np.maximum(squared, 0.0)))


def spectral_frequencies(kernel: str, n: int, d: int, *, rng: RngLike = None) -> np.ndarray:
    """``n`` frequencies ``(n, d)`` drawn from the kernel's spectral density at unit lengthscale."""
    check_choice("kernel", kernel, KERNELS)
    generator = as_generator(rng)
    draws = generator.standard_normal((n, d))
    if kernel == "rbf":
        return draws
    dof = 2.0 * _NU[kernel]
    return draws * np.sqrt(dof / generator.chisquare(dof, size=(n, 1)))


def check_lengthscale(lengthscale: Any, d: int) -> np.ndarray:
    """``lengthscale`` (a number or ``(d,)``) as a ``(d,)`` array of finite numbers > 0."""
    array = np.asarray(lengthscale, dtype=np.float64)
    if array.ndim == 0:
        array = np.full(d, float(array))
    if array.shape != (d,) or not np.all(np.isfinite(array)) or np.any(array <= 0):
        raise InputError(
            f"`lengthscale` must be a number > 0 or one per feature, shape ({d},); "
            f"got {lengthscale!r}."
        )
    return array
