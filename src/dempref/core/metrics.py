r"""Evaluation metrics."""

from __future__ import annotations

from typing import Any

import numpy as np

from dempref.errors import InputError
from dempref.util._checks import as_float_array


def alignment(true_weights: Any, samples: Any) -> float:
    r"""Mean cosine similarity between the true weights and the belief samples.

    .. math:: m = \frac{1}{M} \sum_{\bar w \in \Omega}
        \frac{w^* \cdot \bar w}{\lVert w^* \rVert \lVert \bar w \rVert}

    Args:
        true_weights: ``(d,)``.
        samples: ``(M, d)`` weight samples (or a :class:`BeliefSamples`).

    Returns:
        A number in ``[-1, 1]``; 1 means every sample points along ``w*``.
    """
    weights = getattr(samples, "weights", samples)
    w_true = as_float_array("true_weights", true_weights, ndim=1, shape_hint="(d,)")
    w = as_float_array("samples", weights, ndim=2, shape_hint="(M, d)")
    if w.shape[1] != len(w_true):
        raise InputError(f"samples have d = {w.shape[1]} but true_weights has {len(w_true)}.")
    norm_true = np.linalg.norm(w_true)
    if norm_true == 0:
        raise InputError("`true_weights` must not be the zero vector.")
    norms = np.linalg.norm(w, axis=1)
    cosines = np.divide(w @ w_true, norms * norm_true, out=np.zeros(len(w)), where=norms > 0)
    return float(cosines.mean())


def _paired_rewards(learned: Any, true: Any) -> tuple[np.ndarray, np.ndarray]:
    a = as_float_array("learned", learned, ndim=1, shape_hint="(N,)")
    b = as_float_array("true", true, ndim=1, shape_hint="(N,)")
    if a.shape != b.shape:
        raise InputError(
            f"`learned` and `true` rewards must be of the same trajectories; got {a.shape} "
            f"and {b.shape}."
        )
    return a, b


def kendall_tau(learned: Any, true: Any) -> float:
    r"""Kendall's rank correlation (tau-b) between learned and true rewards of trajectories.

    Args:
        learned: ``(N,)`` learned rewards (e.g. the posterior mean) of held-out trajectories.
        true: ``(N,)`` their true rewards.

    Returns:
        A number in ``[-1, 1]``: 1 when the learned reward orders every pair as the true one
        does. 0 when either reward is constant (it orders nothing).
    """
    from scipy.stats import kendalltau

    a, b = _paired_rewards(learned, true)
    if len(a) < 2 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return 0.0
    return float(kendalltau(a, b).statistic)


def normalized_regret(learned: Any, true: Any) -> float:
    r"""Regret of the trajectory that is best under the learned reward, within a set.

    .. math:: \frac{\max_i R^*_i - R^*_{\hat\imath}}{\max_i R^*_i - \mathrm{mean}_i R^*_i},
        \qquad \hat\imath = \arg\max_i \hat R_i

    Args:
        learned: ``(N,)`` learned rewards of the set's trajectories.
        true: ``(N,)`` their true rewards.

    Returns:
        0 when the learned reward picks a truly best trajectory, 1 for a pick no better
        than a random one on average (more is worse than random); 0 for a constant truth.
    """
    a, b = _paired_rewards(learned, true)
    gap = b.max() - b.mean()
    if gap <= 0:
        return 0.0
    return float((b.max() - b[int(np.argmax(a))]) / gap)


def linear_fits(rewards: Any, features: Any) -> np.ndarray:
    r"""Each sample's least-squares linear fit of rewards that are not linear.

    For each sample ``m`` the rewards ``R[m]`` of trajectories with features ``Phi``
    ``(N, d)`` are fitted by ``w_m . Phi + c_m``.

    Args:
        rewards: ``(M, N)`` rewards of the trajectories under each sample.
        features: ``(N, d)`` their features (``N > d``).

    Returns:
        The weights ``w_m``, ``(M, d)`` (the offsets ``c_m`` are dropped).
    """
    phi = as_float_array("features", features, ndim=2, shape_hint="(N, d)")
    values = as_float_array("rewards", rewards, ndim=2, shape_hint="(M, N)")
    if values.shape[1] != len(phi) or len(phi) <= phi.shape[1]:
        raise InputError(
            f"`rewards` must be (M, N) for the N = {len(phi)} trajectories of `features` "
            f"(N > d = {phi.shape[1]}); got {values.shape}."
        )
    design = np.column_stack([phi, np.ones(len(phi))])
    coefficients, *_ = np.linalg.lstsq(design, values.T, rcond=None)
    return coefficients[:-1].T


def fitted_alignment(true_weights: Any, rewards: Any, features: Any) -> float:
    r"""Alignment of rewards that are not linear: of each sample's least-squares linear fit
    (:func:`linear_fits`).

    The mean cosine between ``w*`` and the fitted ``w_m``, as :func:`alignment` is for
    linear samples. For linear rewards ``R[m] = w_m . Phi`` it equals :func:`alignment`
    (up to the fit's rounding).

    Args:
        true_weights: ``(d,)``.
        rewards: ``(M, N)`` rewards of the trajectories under each sample.
        features: ``(N, d)`` their features (``N > d``).
    """
    return alignment(true_weights, linear_fits(rewards, features))
