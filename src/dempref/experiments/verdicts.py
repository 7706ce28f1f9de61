"""Verdicts on the paper's hypotheses that can come out either way.

A hypothesis says that one variant (``a``) beats another (``b``) on a per-run
measure. Runs are paired (the same simulated user under both variants), so
each domain gives paired differences ``a - b``:

- a one-sided paired t-test of ``a > b`` (and of ``b > a``), whose p-values
  are Holm-corrected across the domains of the hypothesis;
- a one-sided Wilcoxon signed-rank test of ``a > b``, reported beside it;
- the mean difference with its 95 % t confidence interval.

The verdict per (hypothesis, domain):

- ``supported``: the corrected p of ``a > b`` is below ``alpha``;
- ``contradicted``: the corrected p of ``b > a`` is below ``alpha``;
- ``not significant``: neither, and the mean difference favours ``a``;
- ``opposite, not significant``: neither, and it favours ``b`` (or is zero).

A higher mean alone is never enough.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

ALPHA = 0.05
"""Significance level of every verdict (after Holm correction)."""

SUPPORTED = "supported"
NOT_SIGNIFICANT = "not significant"
OPPOSITE = "opposite, not significant"
CONTRADICTED = "contradicted"
VERDICTS = (SUPPORTED, NOT_SIGNIFICANT, OPPOSITE, CONTRADICTED)
NOT_TESTED = "not tested in simulation"
"""A claim about people (what they prefer) that simulated users cannot test; listed so
that the claims table has every claim, never counted as a verdict."""


@dataclass(frozen=True)
class Comparison:
    """The paired comparison of ``a`` against ``b`` in one domain.

    Attributes:
        n: pairs with both values finite.
        mean_a, mean_b: the means.
        difference: mean of ``a - b``.
        ci_low, ci_high: its 95 % confidence interval (t distribution).
        p_greater: one-sided paired t-test p-value of ``a > b`` (uncorrected).
        p_less: the same for ``b > a``.
        p_wilcoxon: one-sided Wilcoxon signed-rank p-value of ``a > b``.
    """

    n: int
    mean_a: float
    mean_b: float
    difference: float
    ci_low: float
    ci_high: float
    p_greater: float
    p_less: float
    p_wilcoxon: float


def compare(a: np.ndarray, b: np.ndarray) -> Comparison:
    """Paired comparison of per-run values ``a`` and ``b`` ``(n_runs,)``; NaN pairs dropped."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"paired values need equal shapes; got {a.shape} and {b.shape}.")
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    n = len(a)
    if n == 0:
        nan = math.nan
        return Comparison(0, nan, nan, nan, nan, nan, 1.0, 1.0, 1.0)
    diff = a - b
    mean = float(diff.mean())
    sd = float(diff.std(ddof=1)) if n > 1 else 0.0
    if n < 2 or sd == 0.0:
        # No spread: the t-test is undefined. Equal values prove nothing either way; a
        # constant nonzero difference over two or more runs is as one-sided as it gets.
        exact = n >= 2 and mean != 0.0
        p_greater = 0.0 if exact and mean > 0 else 1.0
        p_less = 0.0 if exact and mean < 0 else 1.0
        return Comparison(
            n, float(a.mean()), float(b.mean()), mean, mean, mean, p_greater, p_less, p_greater
        )
    from scipy import stats  # here: importing dempref needs no SciPy

    half = float(stats.t.ppf(0.975, n - 1)) * sd / math.sqrt(n)
    p_greater = float(stats.ttest_rel(a, b, alternative="greater").pvalue)
    p_less = float(stats.ttest_rel(a, b, alternative="less").pvalue)
    nonzero = diff[diff != 0]
    p_wilcoxon = (
        float(stats.wilcoxon(nonzero, alternative="greater").pvalue) if len(nonzero) else 1.0
    )
    return Comparison(
        n,
        float(a.mean()),
        float(b.mean()),
        mean,
        mean - half,
        mean + half,
        p_greater,
        p_less,
        p_wilcoxon,
    )


def holm(p_values: list[float] | np.ndarray) -> np.ndarray:
    """Holm's step-down correction of ``m`` p-values (controls the family-wise error).

    The ``i``-th smallest p-value becomes ``max_{j <= i} min(1, (m - j + 1) p_(j))``.
    """
    p = np.asarray(p_values, dtype=float)
    m = len(p)
    if m == 0:
        return p.copy()
    order = np.argsort(p, kind="stable")
    scaled = np.minimum(1.0, (m - np.arange(m)) * p[order])
    adjusted = np.empty(m)
    adjusted[order] = np.maximum.accumulate(scaled)
    return adjusted


def verdict(p_greater: float, p_less: float, difference: float, alpha: float = ALPHA) -> str:
    """The verdict from corrected one-sided p-values and the mean difference."""
    if p_greater < alpha:
        return SUPPORTED
    if p_less < alpha:
        return CONTRADICTED
    return NOT_SIGNIFICANT if difference > 0 else OPPOSITE


@dataclass(frozen=True)
class Verdict:
    """One verdict of a hypothesis in one domain.

    Attributes:
        domain: the domain.
        comparison: the paired statistics.
        p_holm: Holm-corrected p of ``a > b`` across the hypothesis's domains.
        p_holm_less: Holm-corrected p of ``b > a``.
        verdict: one of :data:`VERDICTS`.
    """

    domain: str
    comparison: Comparison
    p_holm: float
    p_holm_less: float
    verdict: str


def judge(pairs: dict[str, tuple[np.ndarray, np.ndarray]], alpha: float = ALPHA) -> list[Verdict]:
    """Verdicts of "``a`` beats ``b``" in each domain, Holm-corrected across the domains.

    Args:
        pairs: domain -> (``a``, ``b``), paired per-run values.
        alpha: significance level.
    """
    comparisons = {domain: compare(a, b) for domain, (a, b) in pairs.items()}
    greater = holm([c.p_greater for c in comparisons.values()])
    less = holm([c.p_less for c in comparisons.values()])
    return [
        Verdict(domain, c, float(pg), float(pl), verdict(pg, pl, c.difference, alpha))
        for (domain, c), pg, pl in zip(comparisons.items(), greater, less, strict=True)
    ]


def describe(c: Comparison, *, digits: int = 3) -> str:
    """The comparison in words: means, difference with its interval, and the raw p-values."""
    return (
        f"{c.mean_a:.{digits}f} vs {c.mean_b:.{digits}f}; difference {c.difference:+.{digits}f} "
        f"[{c.ci_low:+.{digits}f}, {c.ci_high:+.{digits}f}], n = {c.n}; paired t p = "
        f"{c.p_greater:.2g}, Wilcoxon p = {c.p_wilcoxon:.2g}"
    )
