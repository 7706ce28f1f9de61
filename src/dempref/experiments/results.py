"""The long table of a sweep's rows, and the statistics drawn from it."""

from __future__ import annotations

import csv
import math
import warnings
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dempref.experiments.common import COLUMNS
from dempref.experiments.verdicts import (
    ALPHA,
    CONTRADICTED,
    SUPPORTED,
    Comparison,
    Verdict,
    describe,
    judge,
)


class Table:
    """Rows of a sweep with accessors by (domain, variant).

    Args:
        rows: dicts with at least the :data:`COLUMNS`.
    """

    def __init__(self, rows: list[dict[str, Any]]) -> None:
        self.rows = rows
        self._index: dict[tuple[str, str], dict[int, list[dict[str, Any]]]] = defaultdict(
            lambda: defaultdict(list)
        )
        for row in rows:
            self._index[row["domain"], row["variant"]][int(row["run"])].append(row)

    @property
    def domains(self) -> list[str]:
        """Domains in first-seen order."""
        return list(dict.fromkeys(r["domain"] for r in self.rows))

    @property
    def variants(self) -> list[str]:
        """Variants in first-seen order."""
        return list(dict.fromkeys(r["variant"] for r in self.rows))

    def curves(self, domain: str, variant: str, column: str = "alignment") -> np.ndarray:
        """``(n_runs, n_queries + 1)`` values of ``column``; NaN where a run has no row."""
        runs = self._index.get((domain, variant), {})
        if not runs:
            return np.zeros((0, 0))
        length = max(max(int(r["query"]) for r in rs) for rs in runs.values()) + 1
        out = np.full((len(runs), length), np.nan)
        for i, run in enumerate(sorted(runs)):
            for r in runs[run]:
                value = r.get(column, "")
                out[i, int(r["query"])] = float(value) if value not in ("", None) else np.nan
        return out

    def write_csv(self, path: Path) -> Path:
        """Write the rows in long form, the standard columns first."""
        extra = sorted({k for r in self.rows for k in r} - set(COLUMNS))
        with open(path, "w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=[*COLUMNS, *extra], extrasaction="ignore")
            writer.writeheader()
            for row in self.rows:
                writer.writerow(row)
        return path

    def summary(self) -> list[dict[str, Any]]:
        """Mean and standard error of alignment per (domain, variant, query)."""
        out = []
        for domain in self.domains:
            for variant in self.variants:
                curves = self.curves(domain, variant)
                if not curves.size:
                    continue
                mean, se = mean_se(curves)
                for q in range(curves.shape[1]):
                    out.append(
                        {
                            "domain": domain,
                            "variant": variant,
                            "query": q,
                            "alignment_mean": _num(mean[q]),
                            "alignment_se": _num(se[q]),
                            "n_runs": int(np.sum(np.isfinite(curves[:, q]))),
                        }
                    )
        return out


def mean_se(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard error over the first axis, ignoring NaN."""
    count = np.sum(np.isfinite(values), axis=0)
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns give NaN, as meant
        mean = np.nanmean(values, axis=0) if values.size else np.zeros(0)
        sd = np.nanstd(values, axis=0, ddof=1) if values.shape[0] > 1 else np.zeros_like(mean)
        se = np.where(count > 1, sd / np.sqrt(np.maximum(count, 1)), 0.0)
    return mean, se


def _num(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


@dataclass(frozen=True)
class Finding:
    """The verdict on one of the paper's hypotheses in one domain.

    Attributes:
        hypothesis: e.g. ``"H5"``.
        claim: what the paper claims.
        domain: the domain.
        verdict: one of :data:`~dempref.experiments.verdicts.VERDICTS`.
        statistic: the evidence in words (means, difference with its interval, tests).
        comparison: the paired statistics, when the claim is a paired comparison.
        p_holm: the Holm-corrected one-sided p-value of the claimed direction.
        p_holm_opposite: the same for the opposite direction.
    """

    hypothesis: str
    claim: str
    domain: str
    verdict: str
    statistic: str
    comparison: Comparison | None = None
    p_holm: float = math.nan
    p_holm_opposite: float = math.nan

    @property
    def supported(self) -> bool:
        """Whether the verdict is ``supported``."""
        return self.verdict == SUPPORTED

    @property
    def p_shown(self) -> tuple[str, float]:
        """The p-value the verdict rests on, and its name: the opposite direction's for a
        contradicted claim, the claimed direction's otherwise."""
        if self.verdict == CONTRADICTED:
            return "Holm p of the opposite", self.p_holm_opposite
        return "Holm p", self.p_holm


Measure = Callable[[Table, str, str], np.ndarray]
"""Per-run values ``(n_runs,)`` of a variant in a domain: ``(table, domain, variant)``."""


def mean_over_queries(table: Table, domain: str, variant: str) -> np.ndarray:
    """Each run's mean alignment over queries 1.. (the area under its learning curve)."""
    curves = table.curves(domain, variant)
    if not curves.size or curves.shape[1] < 2:
        return np.zeros(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(curves[:, 1:], axis=1)


def at_query(query: int, column: str = "alignment") -> Measure:
    """The measure "``column`` after ``query`` queries" of each run."""

    def measure(table: Table, domain: str, variant: str) -> np.ndarray:
        curves = table.curves(domain, variant, column)
        if not curves.size or curves.shape[1] <= query:
            return np.zeros(0)
        return curves[:, query]

    return measure


def _holm_words(v: Verdict) -> str:
    if v.verdict == CONTRADICTED:
        return (
            f"Holm p of the opposite direction = {v.p_holm_less:.2g} (of the claim: {v.p_holm:.2g})"
        )
    return f"Holm p = {v.p_holm:.2g}"


def findings_from_pairs(
    hypothesis: str,
    claim: str,
    pairs: dict[str, tuple[np.ndarray, np.ndarray]],
    *,
    what: str,
    alpha: float = ALPHA,
    digits: int = 3,
) -> list[Finding]:
    """Findings of "``a`` beats ``b``" per domain, from paired per-run values."""
    pairs = {d: ab for d, ab in pairs.items() if len(ab[0]) and len(ab[1])}
    return [
        Finding(
            hypothesis,
            claim,
            v.domain,
            v.verdict,
            f"{what}: {describe(v.comparison, digits=digits)}; " + _holm_words(v),
            v.comparison,
            v.p_holm,
            v.p_holm_less,
        )
        for v in judge(pairs, alpha)
    ]


def better_findings(
    table: Table,
    hypothesis: str,
    claim: str,
    better: str,
    worse: str,
    domains: list[str] | None = None,
    *,
    measure: Measure = mean_over_queries,
    what: str = "mean alignment over queries",
    alpha: float = ALPHA,
) -> list[Finding]:
    """Findings that ``better`` beats ``worse`` on ``measure`` (paired across runs), one
    per domain, Holm-corrected across the domains."""
    pairs = {}
    for domain in domains or table.domains:
        a, b = measure(table, domain, better), measure(table, domain, worse)
        if len(a) and len(a) == len(b):
            pairs[domain] = (a, b)
    return findings_from_pairs(
        hypothesis, claim, pairs, what=f"{what}, {better} vs {worse}", alpha=alpha
    )
