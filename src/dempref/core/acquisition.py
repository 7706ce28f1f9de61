r"""Acquisition functions: how valuable each candidate query is under the belief.

The simple functions (:func:`information_gain`, :func:`volume_removal`,
:func:`maxmin_volume_removal`) take the probability array ``p[m, q, k]`` — the
probability of answer ``k`` to candidate query ``q`` under belief sample
``m``, shape ``(M, n, A)`` — and return one value per candidate, shape
``(n,)``; higher is better. ``log_p`` may be passed alongside ``p`` (the
choice models compute it anyway) to save the logarithms.

Some functions need more than ``p``: the candidates' features, the belief
samples, or random draws. They follow the extended protocol of
:class:`Acquisition`:

* ``prepare(samples, rng) -> context`` is called **once per selection**
  (before the candidates are scanned in chunks and threads), so random draws
  and per-belief precomputations never depend on the chunking;
* ``evaluate(p, log_p, features, context) -> (n,)`` scores one chunk of
  candidates ``features`` ``(n, K, d)``; ``p`` and ``log_p`` are ``None``
  when ``needs_probabilities`` is false (the search then skips the choice
  model altogether).

Rewards in :func:`regret`, :func:`max_regret` and :func:`thompson` use the
belief samples scaled to unit norm: the learned quantity is the direction of
``w`` (the alignment metric), and unit weights make the regrets of different
samples comparable.

References:
    Bıyık et al., *Learning Reward Functions from Diverse Sources of Human
    Feedback*, IJRR 2022: volume removal eq. (VR2), information gain eq. (IG2).
    Sadigh et al., *Active Preference-Based Learning of Reward Functions*, RSS
    2017 (volume removal and its max-min form).
    Katz et al., *Learning an Urban Air Mobility Encounter Model from Expert
    Preferences*, DASC 2019 (disagreement).
    Wilde, Kulić, Smith, *Active Preference Learning using Maximum Regret*,
    IROS 2020 (regret).
    Tucker et al., *Preference-Based Learning for Exoskeleton Gait
    Optimization*, ICRA 2020; Sui et al., *Multi-dueling Bandits with
    Dependent Arms*, UAI 2017 (Thompson sampling of queries).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from dempref.errors import InputError
from dempref.util._checks import check_choice
from dempref.util.registry import Registry

_LOG2 = np.log(2.0)


def _entropy_terms(p: np.ndarray, log_p: np.ndarray | None) -> np.ndarray:
    """``p * log p`` with ``0 * log 0 = 0``, elementwise."""
    with np.errstate(divide="ignore", invalid="ignore"):
        if log_p is None:
            log_p = np.log(p)
        return np.where(p > 0, p * log_p, 0)


def information_gain(p: np.ndarray, log_p: np.ndarray | None = None) -> np.ndarray:
    r"""Expected information gain about ``w`` from each query, in bits; eq. (IG2).

    .. math::
        \frac{1}{M} \sum_k \sum_m p_{mk} \log_2 \frac{M p_{mk}}{\sum_{m'} p_{m'k}}
        = H(\bar p) - \frac{1}{M}\sum_m H(p_m)

    which is the mutual information between the answer and a sample drawn
    uniformly from the belief samples; it is ``>= 0`` and 0 for a trivial
    query whose options are identical.

    Args:
        p: ``(M, n, A)`` answer probabilities.
        log_p: ``(M, n, A)`` their logarithms, optional (faster).

    Returns:
        ``(n,)`` information gain in bits.
    """
    n_samples = p.shape[0]
    if log_p is None:
        terms = _entropy_terms(p, None)
    else:
        terms = p * log_p
    # Reduce over the leading (sample) axis first: contiguous and much faster.
    mean_neg_entropy = terms.sum(axis=0).sum(axis=1) / n_samples
    unsafe = np.isnan(mean_neg_entropy)
    if unsafe.any():  # 0 * log 0 where log_p held -inf
        mean_neg_entropy[unsafe] = (
            _entropy_terms(p[:, unsafe], None).sum(axis=0).sum(axis=1) / n_samples
        )
    p_bar = p.sum(axis=0) / n_samples
    answer_entropy = -_entropy_terms(p_bar, None).sum(axis=1)
    # Both terms are entropies of the same answer; rounding may leave -1e-16.
    return np.maximum(answer_entropy + mean_neg_entropy, 0) / _LOG2


def volume_removal(p: np.ndarray, log_p: np.ndarray | None = None) -> np.ndarray:
    r"""Expected volume removed by each query; eq. (VR2), higher is better.

    .. math:: 1 - \sum_k \Big(\frac{1}{M}\sum_m p_{mk}\Big)^2

    Known failure (Theorem 1): with strict queries the trivial query of
    identical options is a global maximum.

    Args:
        p: ``(M, n, A)`` answer probabilities.
        log_p: unused; accepted so that all acquisition functions share a signature.

    Returns:
        ``(n,)`` values in ``[0, 1 - 1/A]``.
    """
    p_bar = p.sum(axis=0) / p.shape[0]
    return 1.0 - np.square(p_bar).sum(axis=1)


def maxmin_volume_removal(p: np.ndarray, log_p: np.ndarray | None = None) -> np.ndarray:
    r"""Volume removed by the least informative answer: the max-min form of Sadigh et al. 2017.

    .. math:: \min_k \Big(1 - \frac{1}{M}\sum_m p_{mk}\Big) = 1 - \max_k \bar p_k

    Sadigh et al. (RSS 2017, Sec. IV) maximize the volume removed in the
    worst case over the answers instead of in expectation: a query is only as
    good as its least informative answer. It shares the flaw of volume
    removal (Theorem 1): with strict queries the trivial query of identical
    options reaches the maximum ``1 - 1/K``. With two answers (strict,
    ``K = 2``) both it and volume removal decrease with
    :math:`|\bar p_0 - 1/2|`, so they pick the same query; they differ for
    weak queries (three answers) and for ``K >= 3``.

    Args:
        p: ``(M, n, A)`` answer probabilities.
        log_p: unused.

    Returns:
        ``(n,)`` values in ``[0, 1 - 1/A]``.
    """
    p_bar = p.sum(axis=0) / p.shape[0]
    return 1.0 - p_bar.max(axis=1)


def _unit_weights(samples: Any) -> np.ndarray:
    weights = np.asarray(getattr(samples, "weights", samples), dtype=np.float64)
    norms = np.linalg.norm(weights, axis=1, keepdims=True)
    return np.divide(weights, norms, out=np.zeros_like(weights), where=norms > 0)


def _unit_rewards(weights: np.ndarray, features: np.ndarray) -> np.ndarray:
    """``R[m, q, k] = w_m . F[q, k]``, ``(M, n, K)``, in the features' dtype."""
    n, k, d = features.shape
    flat = features.reshape(n * k, d) @ weights.astype(features.dtype, copy=False).T
    return flat.reshape(n, k, -1).transpose(2, 0, 1)


def _pair_gaps(weights: np.ndarray, features: np.ndarray) -> np.ndarray:
    """``R[m, q, 0] - R[m, q, 1]`` of two-option queries, ``(M, n)``."""
    return weights.astype(features.dtype, copy=False) @ (features[:, 0] - features[:, 1]).T


def prepare_disagreement(samples: Any, rng: np.random.Generator) -> np.ndarray:
    """The belief samples' weights, ``(M, d)`` float64."""
    return np.asarray(getattr(samples, "weights", samples), dtype=np.float64)


def disagreement(
    p: np.ndarray, log_p: np.ndarray | None, features: np.ndarray, context: np.ndarray
) -> np.ndarray:
    r"""How strongly plausible, far-apart reward hypotheses disagree about the answer.

    .. math::
        \frac{1}{M^2} \sum_{a, b} \lVert w_a - w_b \rVert^2 \;
            \tfrac12 \lVert p_a(Q) - p_b(Q) \rVert^2

    Katz et al. (2019) pick a pair of weights that is both probable (the
    product of their belief probabilities) and far apart (a λ-weighted
    distance), and ask the query that tells them apart. Here the pairs are
    drawn from the belief itself (the belief samples, so probable pairs count
    as often as they are probable), each weighted by its squared distance,
    and the query's value is how differently the two would answer it. The
    trivial query of identical options has value 0 (every hypothesis answers
    alike), unlike volume removal. Both squared norms expand into sums over
    ``a`` and ``b`` separately, so the double sum costs ``O(M n A d)``, not
    ``O(M^2 n A)``.

    Args:
        p: ``(M, n, A)`` answer probabilities.
        log_p: unused.
        features: unused.
        context: ``(M, d)`` weights from :func:`prepare_disagreement`.

    Returns:
        ``(n,)`` values ``>= 0``.
    """
    m, n, a = p.shape
    w = context.astype(p.dtype, copy=False)
    flat = p.reshape(m, n * a)  # matrix products below run on BLAS
    s = np.einsum("md,md->m", w, w)  # |w_a|^2
    t = np.square(flat).reshape(m, n, a).sum(axis=2)  # |p_a|^2 per query, (M, n)
    sum_p = flat.sum(axis=0)  # (n * A,)
    wp = w.T @ flat  # sum_a w_a p_a per query, (d, n * A)
    total = (
        2 * m * (s @ t)
        + 2 * s.sum() * t.sum(axis=0)
        - 4 * ((s @ flat) * sum_p).reshape(n, a).sum(axis=1)
        - 4 * (t.T @ w) @ w.sum(axis=0)
        + 4 * np.square(wp).sum(axis=0).reshape(n, a).sum(axis=1)
    )
    return np.maximum(total, 0) / (2 * m * m)


def prepare_unit_weights(samples: Any, rng: np.random.Generator) -> np.ndarray:
    """Belief samples scaled to unit norm, ``(M, d)``."""
    return _unit_weights(samples)


def regret(
    p: np.ndarray | None, log_p: np.ndarray | None, features: np.ndarray, context: np.ndarray
) -> np.ndarray:
    r"""Expected regret between two hypotheses drawn from the belief.

    .. math::
        \mathbb{E}_{a, b}\big[R_a(\xi_a) - R_a(\xi_b)\big]
        = \frac{1}{M}\sum_m \Big(\max_k R_{mk} - \sum_k c_k R_{mk}\Big)

    with :math:`\xi_m` the option of the query best under sample ``m`` and
    :math:`c_k` the fraction of samples whose best option is ``k``. Wilde et
    al. (2020) ask the pair of trajectories optimal under two weights whose
    regret — the reward one loses by following the other's optimum — is
    largest; over a candidate set this is the query on which acting on the
    wrong plausible hypothesis costs most, on average over the belief. 0 for
    a query whose options are equally good under every sample. Rewards of
    unit-norm weights, as differences (APReL's ratio form needs positive
    rewards, which it does not check).

    Args:
        p, log_p: unused (``needs_probabilities`` is false).
        features: ``(n, K, d)`` candidates.
        context: ``(M, d)`` unit weights from :func:`prepare_unit_weights`.

    Returns:
        ``(n,)`` values ``>= 0``.
    """
    k = features.shape[1]
    if k == 2:  # with gap = R_0 - R_1: mean(max(gap, 0)) - share(best = 0) * mean(gap)
        gap = _pair_gaps(context, features)
        share0 = (gap >= 0).mean(axis=0)
        return np.maximum(np.maximum(gap, 0).mean(axis=0) - share0 * gap.mean(axis=0), 0)
    r = _unit_rewards(context, features)  # (M, n, K)
    best = r.argmax(axis=2)  # (M, n)
    shares = (best[..., None] == np.arange(k)).mean(axis=0)  # (n, K)
    return np.maximum(r.max(axis=2).mean(axis=0) - np.einsum("mnk,nk->n", r, shares) / len(r), 0)


def max_regret(
    p: np.ndarray | None, log_p: np.ndarray | None, features: np.ndarray, context: np.ndarray
) -> np.ndarray:
    r"""Worst-case (maximum) regret over pairs of belief samples; Wilde et al. 2020.

    .. math::
        \max_{a, b:\ \xi_a \neq \xi_b}
        \big[R_a(\xi_a) - R_a(\xi_b)\big] + \big[R_b(\xi_b) - R_b(\xi_a)\big]

    The max-min counterpart of :func:`regret`: the value of a query is the
    largest symmetric regret between two hypotheses of the belief that
    prefer different options of it (0 when all samples prefer the same
    option). It is the criterion of Wilde et al. (the pair of maximum regret)
    restricted to the candidates; vectorized as a masked maximum over the
    samples, ``O(M n K^2)``.

    Args:
        p, log_p: unused.
        features: ``(n, K, d)``.
        context: ``(M, d)`` unit weights.

    Returns:
        ``(n,)`` values ``>= 0``.
    """
    k = features.shape[1]
    if k == 2:  # the pair of extreme gaps R_0 - R_1 of opposite signs
        gap = _pair_gaps(context, features)
        top, bottom = gap.max(axis=0), gap.min(axis=0)
        return np.where((top >= 0) & (bottom < 0), top - bottom, 0.0)
    r = _unit_rewards(context, features)  # (M, n, K)
    gap = r.max(axis=2, keepdims=True) - r  # regret of sample m for option j: (M, n, K)
    best = r.argmax(axis=2)[..., None] == np.arange(k)  # (M, n, K) one-hot
    # h[q, i, j] = max over samples whose best option is i of their regret for option j.
    h = np.where(best[..., :, None], gap[..., None, :], -np.inf).max(axis=0)  # (n, K, K)
    pair = h + h.transpose(0, 2, 1)
    pair[:, np.arange(k), np.arange(k)] = -np.inf
    out = pair.reshape(len(features), -1).max(axis=1)
    return np.where(np.isfinite(out), out, 0.0)


def prepare_thompson(samples: Any, rng: np.random.Generator) -> np.ndarray:
    """The belief samples, unit norm, in a random order drawn once: ``(M, d)``."""
    weights = _unit_weights(samples)
    return weights[rng.permutation(len(weights))]


def thompson(
    p: np.ndarray | None, log_p: np.ndarray | None, features: np.ndarray, context: np.ndarray
) -> np.ndarray:
    r"""Thompson sampling of a query: options that are optimal under K posterior draws.

    .. math:: \max_{\sigma} \sum_{i=1}^{K} \tilde w_i \cdot \Phi(\xi_{\sigma(i)})

    ``K`` distinct belief samples :math:`\tilde w_1..\tilde w_K` are drawn once
    per selection (:func:`prepare_thompson`); the value of a query is the
    total reward of its options when each is matched to the draw it serves
    best. Its maximizer over a trajectory set's tuples is the tuple of the
    draws' optimal trajectories — the query of self-sparring / CoSpar
    (Sui et al. 2017, Tucker et al. 2020) that APReL implements by planning
    for each sample. Explores by posterior sampling, not by information.

    Args:
        p, log_p: unused.
        features: ``(n, K, d)``.
        context: ``(M, d)`` shuffled unit weights; the first ``K`` are the draws.

    Returns:
        ``(n,)`` values.
    """
    k = features.shape[1]
    if len(context) < k:
        raise InputError(
            f"Thompson sampling needs at least K = {k} belief samples; got {len(context)}."
        )
    r = _unit_rewards(context[:k], features)  # (K draws, n, K options)
    perms = np.array(list(itertools.permutations(range(k))))
    matched = r[np.arange(k)[None, :], :, perms]  # (P, K, n)
    return matched.sum(axis=1).max(axis=0)


def random_values(n: int, rng: np.random.Generator) -> np.ndarray:
    """Uniform random values for ``n`` candidates: the argmax is a uniform pick."""
    return rng.random(n)


Evaluate = Callable[[np.ndarray | None, np.ndarray | None, np.ndarray, Any], np.ndarray]
"""``(p, log_p, features, context) -> (n,)``: the extended scoring signature."""

Prepare = Callable[[Any, np.random.Generator], Any]
"""``(samples, rng) -> context``: called once per selection."""


@dataclass(frozen=True)
class Acquisition:
    """An acquisition function with what the query search needs to know of it.

    Attributes:
        name: the CLI name.
        score: ``(p, log_p) -> (n,)``, the simple form; ``None`` when ``evaluate``
            is given. (The random baseline is not an acquisition: it is a selection
            strategy of its own, :class:`dempref.core.strategies.RandomQuery`.)
        supports_stopping: whether the optimal-stopping rule is meaningful for it
            (Theorem 3 holds for information gain only).
        evaluate: ``(p, log_p, features, context) -> (n,)``, the extended form
            (used instead of ``score`` when given).
        prepare: ``(samples, rng) -> context``, called once per selection;
            ``None``: the context is ``None``.
        needs_probabilities: whether ``evaluate`` reads ``p``/``log_p``; when
            false the search does not compute them.
        fused_kernel: the fused kernel that computes exactly this acquisition
            (``"information"`` or ``"volume"``, :mod:`dempref.core.kernels`), or ``None``.
    """

    name: str
    score: Callable[[np.ndarray, np.ndarray | None], np.ndarray] | None
    supports_stopping: bool
    evaluate: Evaluate | None = None
    prepare: Prepare | None = None
    needs_probabilities: bool = True
    fused_kernel: str | None = None

    def context(self, samples: Any, rng: np.random.Generator) -> Any:
        """The per-selection context: ``prepare(samples, rng)``, or ``None``."""
        return None if self.prepare is None else self.prepare(samples, rng)

    def values(
        self,
        p: np.ndarray | None,
        log_p: np.ndarray | None,
        features: np.ndarray,
        context: Any = None,
    ) -> np.ndarray:
        """Values ``(n,)`` of candidates ``features`` ``(n, K, d)``."""
        if self.evaluate is not None:
            return self.evaluate(p, log_p, features, context)
        if self.score is None:
            raise InputError(f"acquisition {self.name!r} has neither `score` nor `evaluate`.")
        return self.score(p, log_p)


def _check_acquisition(name: str, acquisition: Any) -> None:
    if name == "random":
        raise InputError(
            "'random' names the random baseline (dempref.core.strategies.RandomQuery), not an "
            "acquisition; register yours under another name."
        )
    if not isinstance(acquisition, Acquisition):
        raise InputError(
            f"acquisition {name!r} must be a dempref.core.acquisition.Acquisition; "
            f"got {acquisition!r}."
        )
    if acquisition.name != name:
        raise InputError(
            f"acquisition {name!r} must be registered under its `name`; it says "
            f"{acquisition.name!r}."
        )


ACQUISITIONS: Registry[Acquisition] = Registry(
    "acquisition", argument="acquisition", group="dempref.acquisitions", check=_check_acquisition
)
"""Acquisition functions by CLI name (a live :class:`~dempref.util.registry.Registry`; plugins
join it through the entry-point group ``dempref.acquisitions``)."""
for _acquisition in (
    Acquisition(
        "information", information_gain, supports_stopping=True, fused_kernel="information"
    ),
    Acquisition("volume", volume_removal, supports_stopping=False, fused_kernel="volume"),
    Acquisition("maxmin", maxmin_volume_removal, supports_stopping=False),
    Acquisition(
        "disagreement",
        None,
        supports_stopping=False,
        evaluate=disagreement,
        prepare=prepare_disagreement,
    ),
    Acquisition(
        "regret",
        None,
        supports_stopping=False,
        evaluate=regret,
        prepare=prepare_unit_weights,
        needs_probabilities=False,
    ),
    Acquisition(
        "max-regret",
        None,
        supports_stopping=False,
        evaluate=max_regret,
        prepare=prepare_unit_weights,
        needs_probabilities=False,
    ),
    Acquisition(
        "thompson",
        None,
        supports_stopping=False,
        evaluate=thompson,
        prepare=prepare_thompson,
        needs_probabilities=False,
    ),
):
    ACQUISITIONS.register(_acquisition.name, _acquisition)
del _acquisition


def get_acquisition(name: str) -> Acquisition:
    """Return the acquisition called ``name`` (a key of :data:`ACQUISITIONS`)."""
    check_choice("acquisition", name, ACQUISITIONS)
    return ACQUISITIONS[name]
