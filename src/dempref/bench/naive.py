r"""Plain NumPy references of the acquisitions, for ``dempref bench``.

Each function evaluates one acquisition's formula as written (float64, no
closed forms, no log space, no fusing) over the query set in slabs of
:data:`SLAB` queries, so the reference needs no more memory than a few
``(M, SLAB, A)`` arrays, and returns the index of the best query. They are
what a first implementation would do, timed beside dempref's search to give
its speed-up; the tests of the search itself use independent brute forces.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import Any

import numpy as np

from dempref.core.choice import Ranking, Strict, StrictHinge, Weak
from dempref.core.graded import Graded
from dempref.errors import InputError

SLAB = 20_000
"""Queries evaluated at once by a reference."""


FORMULAS = {
    Strict: "strict",
    Weak: "weak",
    Ranking: "rank",
    StrictHinge: "strict-hinge",
    Graded: "graded",
}
"""The choice models with a reference formula, by class: a subclass or a registered plugin
model may compute something else, so it has none (and is refused, not approximated)."""


def check_reference(model: Any, acquisition: str | None = None) -> None:
    """Raise if there is no reference for ``model`` (or for ``acquisition``).

    Raises:
        InputError: the model is not one of :data:`FORMULAS`' classes, or the acquisition
            not one of :data:`REFERENCES`.
    """
    if type(model) not in FORMULAS:
        raise InputError(
            f"the naive reference has no formula for the {getattr(model, 'name', model)!r} "
            f"choice model ({type(model).__qualname__}); it computes "
            f"{', '.join(FORMULAS.values())} queries only, so `dempref bench` cannot check "
            "a selection under this model."
        )
    if acquisition is not None and acquisition not in REFERENCES:
        raise InputError(
            f"the naive reference has no formula for the {acquisition!r} acquisition; it "
            f"computes {', '.join(REFERENCES)} only, so `dempref bench` cannot check it."
        )


def probabilities(features: np.ndarray, weights: np.ndarray, model: Any) -> np.ndarray:
    r"""``p[m, q, a]`` of every answer: strict (softmax), weak, ranking (Plackett–Luce), the
    hinge normalized, or graded (differences of the ordinal logit's cumulative probabilities).

    Args:
        features: ``(n, K, d)``.
        weights: ``(M, d)``.
        model: a choice model of :data:`FORMULAS` (``beta``, and ``delta`` when weak;
            ``delta`` and ``margin`` when graded).

    Returns:
        ``(M, n, A)`` float64.

    Raises:
        InputError: a model with no formula here (:func:`check_reference`).
    """
    check_reference(model)
    form = FORMULAS[type(model)]
    rewards = model.beta * np.einsum("md,nkd->mnk", weights, features)
    if form == "strict-hinge":
        gap = rewards[..., 1] - rewards[..., 0]
        hinge = np.stack([np.minimum(1, np.exp(-gap)), np.minimum(1, np.exp(gap))], axis=-1)
        return hinge / hinge.sum(axis=-1, keepdims=True)
    if form == "graded":
        gap = rewards[..., 1] - rewards[..., 0]
        tau1, tau2 = model.delta, model.delta + model.margin
        below = [1 / (1 + np.exp(gap - cut)) for cut in (-tau2, -tau1, tau1, tau2)]
        cumulative = [np.zeros_like(gap), *below, np.ones_like(gap)]  # P(a <= k - 1)
        return np.stack([cumulative[k + 1] - cumulative[k] for k in range(5)], axis=-1)
    if form == "weak":
        diff = rewards[..., 1] - rewards[..., 0]
        p0 = 1 / (1 + np.exp(model.delta + diff))
        p1 = 1 / (1 + np.exp(model.delta - diff))
        return np.stack([p0, p1, (np.exp(2 * model.delta) - 1) * p0 * p1], axis=-1)
    exp_rewards = np.exp(rewards)
    if form == "strict":
        return exp_rewards / exp_rewards.sum(axis=-1, keepdims=True)
    k = features.shape[1]
    answers = []
    for ranking in itertools.permutations(range(k)):
        p = np.ones(rewards.shape[:2])
        for i in range(k - 1):
            remaining = sum(exp_rewards[..., j] for j in ranking[i:])
            p = p * exp_rewards[..., ranking[i]] / remaining
        answers.append(p)
    return np.stack(answers, axis=-1)


def information_gain(p: np.ndarray, features: np.ndarray, context: Any) -> np.ndarray:
    r"""Eq. (IG2) as written.

    .. math:: \frac1M \sum_{m,k} p_{mk} \log_2 \frac{M p_{mk}}{\sum_{m'} p_{m'k}}
    """
    n_samples = len(p)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = n_samples * p / p.sum(axis=0, keepdims=True)
        return np.nansum(p * np.log2(ratio), axis=(0, 2)) / n_samples


def volume_removal(p: np.ndarray, features: np.ndarray, context: Any) -> np.ndarray:
    r"""Eq. (VR2): :math:`1 - \sum_k (\frac1M \sum_m p_{mk})^2`."""
    return 1 - (p.mean(axis=0) ** 2).sum(axis=1)


def disagreement(p: np.ndarray, features: np.ndarray, weights: np.ndarray) -> np.ndarray:
    r"""The double sum, one sample ``a`` at a time.

    .. math::
        \frac{1}{M^2}\sum_{a,b}\lVert w_a - w_b\rVert^2 \tfrac12\lVert p_a - p_b\rVert^2
    """
    total = np.zeros(p.shape[1])
    for a in range(len(p)):
        distance = np.square(weights[a] - weights).sum(axis=1)  # (M,)
        gap = 0.5 * np.square(p[a][None] - p).sum(axis=2)  # (M, n)
        total += distance @ gap
    return total / len(p) ** 2


def regret(p: None, features: np.ndarray, unit_weights: np.ndarray) -> np.ndarray:
    r"""Mean over samples of :math:`\max_k R_{mk} - \sum_k c_k R_{mk}`.

    ``c_k`` is the share of samples preferring option ``k``.
    """
    rewards = np.einsum("md,nkd->mnk", unit_weights, features)
    best = rewards.argmax(axis=2)
    k = features.shape[1]
    shares = np.stack([(best == j).mean(axis=0) for j in range(k)], axis=1)  # (n, K)
    expected = (rewards * shares[None]).sum(axis=2)
    return (rewards.max(axis=2) - expected).mean(axis=0)


def thompson(p: None, features: np.ndarray, draws: np.ndarray) -> np.ndarray:
    r"""The best matching of the first ``K`` draws to the options.

    .. math:: \max_\sigma \sum_i \tilde w_i \cdot \Phi(\xi_{\sigma(i)})
    """
    k = features.shape[1]
    best = np.full(len(features), -np.inf)
    for order in itertools.permutations(range(k)):
        total = sum(features[:, order[i]] @ draws[i] for i in range(k))
        best = np.maximum(best, total)
    return best


REFERENCES: dict[str, tuple[Callable[..., np.ndarray], bool]] = {
    "information": (information_gain, True),
    "volume": (volume_removal, True),
    "disagreement": (disagreement, True),
    "regret": (regret, False),
    "thompson": (thompson, False),
}
"""Reference of each benchmarked acquisition, and whether it reads the probabilities."""


def best_query(
    features: np.ndarray, weights: np.ndarray, model: Any, acquisition: str, context: Any = None
) -> int:
    """Index of the best query of ``features`` ``(n, K, d)`` by ``acquisition``'s formula.

    ``context`` is what the acquisition draws once per selection (the
    Thompson draws, unit weights for regret), so that the reference sees the
    same randomness as the search; by default the weights.

    Raises:
        InputError: no reference for ``model`` or ``acquisition`` (:func:`check_reference`).
    """
    check_reference(model, acquisition)
    value_of, needs_p = REFERENCES[acquisition]
    context = weights if context is None else context
    values = []
    for start in range(0, len(features), SLAB):
        slab = features[start : start + SLAB]
        p = probabilities(slab, weights, model) if needs_p else None
        values.append(value_of(p, slab, context))
    return int(np.argmax(np.concatenate(values)))
