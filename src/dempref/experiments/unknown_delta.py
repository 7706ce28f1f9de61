"""Strict vs weak with known delta vs weak with delta learned jointly (appendix).

Every user has their own minimum perceivable difference, ``delta ~ U[0, 2]``. Four
learners: strict queries; weak queries assuming the user's own delta; weak queries
learning delta jointly with ``w`` (uniform prior on ``[0, 5]``); and weak queries
assuming ``delta = 1`` for everyone (a misspecified model). The last one shows how much
the alignment of ``w`` depends on knowing delta at all.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dempref.experiments.protocols import Protocol, easy_paper, same_as_paper
from dempref.experiments.results import Finding, Table, better_findings, mean_over_queries
from dempref.experiments.verdicts import compare

NAME = "unknown-delta"
TITLE = "Unknown minimum perceivable difference (delta ~ U[0, 2] per user)"
DOMAINS = ("lds", "driver", "tosser", "fetch")
DEFAULT_QUERIES = 25
STRICT, KNOWN, LEARNED, ASSUMED = (
    "IG strict",
    "IG weak, known delta",
    "IG weak, learned delta",
    "IG weak, delta assumed 1",
)

_TRUE_DELTA = (0.0, 2.0)

PROTOCOLS = {
    "authors": Protocol(
        "authors",
        "unknown δ as the authors' code ran it.",
        unavailable="the authors' code for this figure (in the easy-questions history) "
        "predates their feature scaling and optimizes queries continuously rather than from a "
        "set; its exact setup cannot be recovered.",
    ),
    "paper": easy_paper("unknown δ as the paper's appendix describes it (true δ ~ U[0, 2])."),
    "ours": same_as_paper("the paper's protocol: the learners are the comparison."),
}
"""The protocols of this experiment."""


def variants(protocol: str | None = None) -> dict[str, dict[str, Any]]:
    common = {"acquisition": "information", "random_delta": _TRUE_DELTA}
    return {
        STRICT: common | {"query": "strict"},
        KNOWN: common | {"query": "weak", "known_delta": True},
        LEARNED: common | {"query": "weak", "learn": ("delta",)},
        ASSUMED: common | {"query": "weak"},
    }


def _final(table: Table, domain: str, column: str) -> np.ndarray:
    curves = table.curves(domain, LEARNED, column)
    if not curves.size:
        return np.zeros(0)
    return curves[:, -1]


def tables(table: Table) -> str:
    lines = [
        "## How well delta is learned, and what knowing it is worth",
        "",
        "Delta: the posterior mean after the last query against the user's true delta. "
        "Differences: mean alignment over queries 1.., paired over runs, with 95 % intervals.",
        "",
        "| domain | delta error (mean abs) | correlation with true delta | known minus learned "
        "| known minus assumed 1 |",
        "|---|---|---|---|---|",
    ]
    for domain in table.domains:
        true, mean = _final(table, domain, "true_delta"), _final(table, domain, "delta_mean")
        ok = np.isfinite(true) & np.isfinite(mean)
        if not ok.sum():
            continue
        error = np.mean(np.abs(true[ok] - mean[ok]))
        corr = np.corrcoef(true[ok], mean[ok])[0, 1] if ok.sum() > 2 else np.nan
        cells = []
        for other in (LEARNED, ASSUMED):
            c = compare(
                mean_over_queries(table, domain, KNOWN), mean_over_queries(table, domain, other)
            )
            cells.append(f"{c.difference:+.3f} [{c.ci_low:+.3f}, {c.ci_high:+.3f}]")
        lines.append(f"| {domain} | {error:.2f} | {corr:.2f} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def findings(table: Table) -> list[Finding]:
    return better_findings(
        table, "δ", "knowing delta helps over learning it", KNOWN, LEARNED
    ) + better_findings(
        table, "δ", "weak queries beat strict even with delta unknown", LEARNED, STRICT
    )
