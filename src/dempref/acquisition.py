r"""Acquisition functions: how valuable each candidate query is under the belief.

Every function takes the probability array ``p[m, q, k]`` — the probability of
answer ``k`` to candidate query ``q`` under belief sample ``m``, shape
``(M, n, A)`` — and returns one value per candidate, shape ``(n,)``; higher is
better. ``log_p`` may be passed alongside ``p`` (the choice models compute it
anyway) to save the logarithms.

References:
    Bıyık et al., *Learning Reward Functions from Diverse Sources of Human
    Feedback*, IJRR 2022: volume removal eq. (VR2), information gain eq. (IG2).
    Sadigh et al., *Active Preference-Based Learning of Reward Functions*, RSS
    2017 (volume removal).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dempref._checks import check_choice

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


def random_values(n: int, rng: np.random.Generator) -> np.ndarray:
    """Uniform random values for ``n`` candidates: the argmax is a uniform pick."""
    return rng.random(n)


@dataclass(frozen=True)
class Acquisition:
    """An acquisition function with what the query search needs to know of it.

    Attributes:
        name: the CLI name.
        score: ``(p, log_p) -> (n,)``, or ``None`` for the random baseline.
        supports_stopping: whether the optimal-stopping rule is meaningful for it
            (Theorem 3 holds for information gain only).
    """

    name: str
    score: Callable[[np.ndarray, np.ndarray | None], np.ndarray] | None
    supports_stopping: bool

    @property
    def is_random(self) -> bool:
        """Whether this is the random baseline (no probabilities needed)."""
        return self.score is None


ACQUISITIONS: dict[str, Acquisition] = {
    "information": Acquisition("information", information_gain, supports_stopping=True),
    "volume": Acquisition("volume", volume_removal, supports_stopping=False),
    "random": Acquisition("random", None, supports_stopping=False),
}
"""Acquisition functions by CLI name."""


def get_acquisition(name: str) -> Acquisition:
    """Return the acquisition called ``name`` (``information``, ``volume`` or ``random``)."""
    check_choice("acquisition", name, ACQUISITIONS)
    return ACQUISITIONS[name]
