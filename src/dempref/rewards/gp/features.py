r"""Random Fourier features: a weight-space form of the Gaussian-process reward.

The reward of a trajectory with features :math:`\Phi(\xi)` is
:math:`f(\xi) = v \cdot z(\Phi(\xi))` with :math:`v \sim N(0, I_D)` and

.. math::
    z(x) = \frac{\sigma}{\sqrt{D/2}}
        \left[\cos(\Omega \tilde x), \; \sin(\Omega \tilde x)\right], \qquad
    \tilde x = \frac{x - \mu}{s \, \ell}

(``D / 2`` frequencies, rows of :math:`\Omega`, drawn from the kernel's spectral
density; :math:`\mu, s` standardize the features on a trajectory set;
:math:`\ell` the lengthscales; :math:`\sigma` the signal scale). Then
:math:`E[f(x) f(y)] = z(x) \cdot z(y)`, an unbiased estimate of the kernel
:math:`k(x, y)` with error of order :math:`\sigma^2 / \sqrt{D}`, so ``f`` is a
draw from (an approximation of) the GP prior, exact as ``D`` grows. Because
``f`` is linear in ``v``, DemPref's choice models, acquisitions, search and
stopping apply unchanged with ``z(Phi)`` as the features and ``v`` as the
weights; only the prior changes (a Gaussian instead of the unit ball).

With a *linear part* (``linear`` = :math:`\lambda > 0`) the map also carries
the standardized features themselves, :math:`z(x) = [\,z_{\rm RFF}(x),\;
\lambda \, (x - \mu) / (s \sqrt d)\,]`, so the prior is the sum of the stationary
GP and a linear reward with prior standard deviation about :math:`\lambda` per
trajectory: kernel :math:`k(x, y) + \lambda^2 \, \hat x \cdot \hat y / d`
(:math:`\hat x = (x - \mu) / s`). A reward that is nearly linear is then
learned through ``d`` weights instead of being built from many bumps.

The paired cosine and sine of each frequency make the estimate depend on
``x - y`` only (no random phases), which halves its variance for the same
``D`` (Sutherland and Schneider, 2015).

References:
    Rahimi, Recht, *Random Features for Large-Scale Kernel Machines*, NIPS 2007.
    Sutherland, Schneider, *On the Error of Random Fourier Features*, UAI 2015.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from dempref.errors import InputError
from dempref.rewards.gp.kernels import (
    KERNELS,
    check_lengthscale,
    exact_kernel,
    spectral_frequencies,
)
from dempref.util._checks import as_float_array, check_choice, check_positive_int
from dempref.util.seeding import RngLike, as_generator

MEDIAN = "median"
"""``lengthscale="median"``: the median distance between standardized trajectories of the set."""

MEDIAN_SAMPLE = 1_000
"""Trajectories (at most) whose pairwise distances give the median lengthscale."""


@dataclass(frozen=True, eq=False)
class RandomFeatures:
    """The feature map ``z`` of one GP reward: fixed frequencies, scales and offsets.

    Build one with :meth:`fit` (standardization constants from a trajectory set).

    Attributes:
        kernel: one of :data:`~dempref.rewards.gp.kernels.KERNELS`.
        mean: ``(d,)`` feature means of the trajectory set.
        scale: ``(d,)`` feature standard deviations (1 where a feature is constant).
        lengthscale: ``(d,)`` lengthscales, in standardized units.
        signal: the signal scale ``sigma`` (prior standard deviation of ``f``).
        frequencies: ``(D / 2, d)`` spectral draws at unit lengthscale.
        linear: ``lambda``, the prior scale of the linear part (0: none).
    """

    kernel: str
    mean: np.ndarray
    scale: np.ndarray
    lengthscale: np.ndarray
    signal: float
    frequencies: np.ndarray
    linear: float = 0.0

    def __post_init__(self) -> None:
        check_choice("kernel", self.kernel, KERNELS)
        if not np.isfinite(self.signal) or self.signal <= 0:
            raise InputError(f"`signal` must be a finite number > 0; got {self.signal!r}.")
        if not np.isfinite(self.linear) or self.linear < 0:
            raise InputError(f"`linear` must be a finite number >= 0; got {self.linear!r}.")

    @classmethod
    def fit(
        cls,
        trajectories: Any,
        *,
        kernel: str = "rbf",
        lengthscale: float | str | Any = MEDIAN,
        signal: float = 1.0,
        n_features: int = 200,
        linear: float = 0.0,
        rng: RngLike = 0,
    ) -> RandomFeatures:
        """Random features standardized on ``trajectories`` ``(N, d)``.

        Args:
            trajectories: ``(N, d)`` features of a trajectory set (e.g. a query set's).
            kernel: ``"rbf"``, ``"matern32"`` or ``"matern52"``.
            lengthscale: a number or ``(d,)`` in standardized units, or
                :data:`MEDIAN` (the median pairwise distance of up to
                :data:`MEDIAN_SAMPLE` standardized trajectories).
            signal: the signal scale ``sigma``.
            n_features: ``D``, an even number (``D / 2`` frequencies).
            linear: the prior scale of a linear part (0: none; it adds ``d`` features).
            rng: draws the frequencies (and the median's subsample).
        """
        features = as_float_array("trajectories", trajectories, ndim=2, shape_hint="(N, d)")
        check_positive_int("n_features", n_features, minimum=2)
        if n_features % 2:
            raise InputError(
                f"`n_features` must be even (a cosine and a sine per frequency); got {n_features}."
            )
        check_choice("kernel", kernel, KERNELS)
        generator = as_generator(rng)
        d = features.shape[1]
        mean = features.mean(axis=0)
        spread = features.std(axis=0)
        scale = np.where(spread > 0, spread, 1.0)
        if isinstance(lengthscale, str):
            check_choice("lengthscale", lengthscale, (MEDIAN,))
            lengths = np.full(d, median_distance((features - mean) / scale, rng=generator))
        else:
            lengths = check_lengthscale(lengthscale, d)
        frequencies = spectral_frequencies(kernel, n_features // 2, d, rng=generator)
        return cls(kernel, mean, scale, lengths, float(signal), frequencies, float(linear))

    # ----- sizes --------------------------------------------------------------------------
    @property
    def d(self) -> int:
        """Dimension of the trajectory features ``Phi``."""
        return len(self.mean)

    @property
    def n_features(self) -> int:
        """Dimension of ``z``: ``D``, plus ``d`` with a linear part."""
        return 2 * len(self.frequencies) + (self.d if self.linear > 0 else 0)

    # ----- the map ------------------------------------------------------------------------
    @cached_property
    def _projection(self) -> tuple[np.ndarray, np.ndarray]:
        """``(d, D/2)`` matrix and ``(D/2,)`` offset with ``Omega x~ = x @ P - c``."""
        matrix = (self.frequencies / (self.scale * self.lengthscale)).T
        return matrix, self.mean @ matrix

    def __call__(self, features: Any, dtype: Any = np.float64) -> np.ndarray:
        """``z`` of features ``(..., d)``: ``(..., D)`` in ``dtype``.

        The projection runs in float64 (``d`` is small); the cosines and sines in
        ``dtype``, so a float32 scan of a query set costs float32 work.
        """
        array = np.asarray(features, dtype=np.float64)
        if array.shape[-1] != self.d:
            raise InputError(
                f"the GP reward was fitted on d = {self.d} features; got features of shape "
                f"{array.shape}."
            )
        matrix, offset = self._projection
        lead = array.shape[:-1]
        angles = (array.reshape(-1, self.d) @ matrix - offset).astype(dtype, copy=False)
        half = len(self.frequencies)
        out = np.empty((len(angles), self.n_features), dtype=dtype)
        np.cos(angles, out=out[:, :half])
        np.sin(angles, out=out[:, half : 2 * half])
        out[:, : 2 * half] *= dtype_scalar(self.signal / np.sqrt(half), dtype)
        if self.linear > 0:
            standardized = (array.reshape(-1, self.d) - self.mean) / self.scale
            out[:, 2 * half :] = standardized * (self.linear / np.sqrt(self.d))
        return out.reshape(*lead, self.n_features)

    def kernel_matrix(self, x: Any, y: Any) -> np.ndarray:
        """The exact kernel ``(n, m)`` that ``z(x) @ z(y).T`` approximates, on raw features."""
        a = (np.asarray(x, dtype=np.float64) - self.mean) / self.scale
        b = (np.asarray(y, dtype=np.float64) - self.mean) / self.scale
        stationary = exact_kernel(
            self.kernel, a, b, lengthscale=self.lengthscale, signal=self.signal
        )
        return stationary + (self.linear**2 / self.d) * (a @ b.T)


def dtype_scalar(value: float, dtype: Any) -> Any:
    """``value`` as a scalar of ``dtype`` (so in-place products keep the array's dtype)."""
    return np.dtype(dtype).type(value)


def median_distance(points: np.ndarray, *, rng: RngLike = None) -> float:
    """Median Euclidean distance between distinct points of ``points`` ``(N, d)``
    (a subsample of at most :data:`MEDIAN_SAMPLE`); 1 when all points coincide."""
    generator = as_generator(rng)
    if len(points) > MEDIAN_SAMPLE:
        points = points[np.sort(generator.choice(len(points), MEDIAN_SAMPLE, replace=False))]
    if len(points) < 2:
        return 1.0
    i, j = np.triu_indices(len(points), k=1)
    distances = np.linalg.norm(points[i] - points[j], axis=1)
    median = float(np.median(distances))
    return median if median > 0 else 1.0
