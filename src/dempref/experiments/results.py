"""The long table of a sweep's rows, and the statistics drawn from it."""

from __future__ import annotations

import csv
import math
import warnings
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from dempref.experiments.common import COLUMNS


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
    """Whether the data support one of the paper's hypotheses.

    Attributes:
        hypothesis: e.g. ``"H5"``.
        claim: what the paper claims.
        supported: whether the measured data support it.
        statistic: the evidence in words (means, test, p-value).
    """

    hypothesis: str
    claim: str
    supported: bool
    statistic: str


def paired_comparison(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """Mean of ``a``, mean of ``b`` and the one-sided paired t-test p-value of ``a > b``."""
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    if len(a) < 2 or np.allclose(a, b):
        return (
            float(np.mean(a)) if len(a) else math.nan,
            float(np.mean(b)) if len(b) else math.nan,
            1.0,
        )
    result = stats.ttest_rel(a, b, alternative="greater")
    return float(a.mean()), float(b.mean()), float(result.pvalue)


def better_finding(
    table: Table,
    hypothesis: str,
    claim: str,
    better: str,
    worse: str,
    domains: list[str] | None = None,
    alpha: float = 0.05,
) -> Finding:
    """Finding that ``better`` has a higher mean alignment over queries 1.. than ``worse``
    (per run, paired across runs, in every domain)."""
    parts, supported = [], True
    for domain in domains or table.domains:
        a = np.nanmean(table.curves(domain, better)[:, 1:], axis=1)
        b = np.nanmean(table.curves(domain, worse)[:, 1:], axis=1)
        if not len(a) or not len(b):
            continue
        mean_a, mean_b, p = paired_comparison(a, b)
        ok = mean_a > mean_b
        supported &= ok
        parts.append(f"{domain}: {mean_a:.3f} vs {mean_b:.3f} (paired t, p = {p:.3g})")
    return Finding(
        hypothesis,
        claim,
        bool(supported and parts),
        f"mean alignment over queries, {better} vs {worse}: " + "; ".join(parts),
    )
