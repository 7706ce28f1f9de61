"""H8: the order of information sources (demonstrations first, Theorem 2).

Weak queries by information gain and one demonstration, the user's best
trajectory of the query set, weighed by the normalized likelihood with the
default ``beta_D`` (informative). Three orders: the demonstration first; queries
chosen without it, with the demonstration added to the evaluated belief after
each answer; no demonstration. The orders share common random numbers: the
same user, demonstration and answer seeds, and the evaluated belief of
"demo after queries" is sampled from the same seed as the learner of "demo
first", so the two agree exactly before any query and every difference after
it comes from the order.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dempref.experiments.protocols import OURS, PAPER, Protocol, Scale, Source
from dempref.experiments.results import Finding, Table, better_findings, mean_over_queries
from dempref.experiments.verdicts import compare

NAME = "order"
TITLE = "Order of information sources (H8)"
DOMAINS = ("lds", "driver", "tosser", "fetch")
DEFAULT_QUERIES = 15
DEFAULT_RUNS = 30
FIRST, AFTER, NONE = "demo first", "demo after queries", "no demo"

_USERS = Source("simulated user", "weak answers, β = 1, δ = 1", f"{PAPER}: its choice models")
PROTOCOLS = {
    "authors": Protocol(
        "authors",
        "the order experiment as the authors' code ran it.",
        unavailable="neither of the authors' repositories contains this experiment.",
    ),
    "paper": Protocol(
        "paper",
        "the order experiment as the paper's text describes it.",
        settings={"beta": 1.0, "demo_likelihood": "paper", "beta_demo": 0.2},
        options={"weights": "sphere"},
        scale=Scale.fitted(runs=30, queries=15, paper_runs=100, report_queries=(0, 1, 5, 10, 15)),
        table=(
            _USERS,
            Source("true weights", "uniform on the unit sphere ('randomly sampled')", PAPER),
            Source("demonstration", "the user's best trajectory of the query set", PAPER),
            Source(
                "demonstration term", "β_D w·Φ_D with β_D = 0.2 (noise-free demonstration)", PAPER
            ),
            Source("queries", "15 weak queries by information gain", PAPER),
        ),
    ),
    "ours": Protocol(
        "ours",
        "the same orders with the library's demonstration likelihood.",
        settings={"beta": 1.0, "demo_likelihood": "normalized"},
        options={"weights": "sphere"},
        scale=Scale.fitted(runs=30, queries=15, paper_runs=100, report_queries=(0, 1, 5, 10, 15)),
        table=(
            _USERS,
            Source("true weights", "uniform on the unit sphere", PAPER),
            Source("demonstration", "the user's best trajectory of the query set", PAPER),
            Source(
                "demonstration term",
                "normalized over 1,000 trajectories of the query set, the library's default β_D",
                OURS,
            ),
        ),
    ),
}
"""The protocols of this experiment."""


def variants(protocol: str | None = None) -> dict[str, dict[str, Any]]:
    common = {"acquisition": "information", "query": "weak", "demo_source": "best-in-set"}
    return {
        FIRST: common | {"n_demos": 1},
        AFTER: common | {"n_demos": 1, "demo_after": True},
        NONE: common | {"n_demos": 0},
    }


def tables(table: Table) -> str:
    lines = [
        "## Paired difference, demo first minus demo after queries",
        "",
        "Per run: alignment after each query (common random numbers), then the mean over "
        "queries 1..; the interval is the 95 % t interval over runs.",
        "",
        "| domain | at query 0 | at query 1 | at query 5 | mean over queries [95 % CI] |",
        "|---|---|---|---|---|",
    ]
    for domain in table.domains:
        first, after = table.curves(domain, FIRST), table.curves(domain, AFTER)
        if not first.size or first.shape != after.shape:
            continue
        diff = first - after
        cells = [f"{np.nanmean(diff[:, q]):+.3f}" if q < diff.shape[1] else "" for q in (0, 1, 5)]
        c = compare(
            mean_over_queries(table, domain, FIRST), mean_over_queries(table, domain, AFTER)
        )
        lines.append(
            f"| {domain} | "
            + " | ".join(cells)
            + f" | {c.difference:+.3f} [{c.ci_low:+.3f}, {c.ci_high:+.3f}] |"
        )
    return "\n".join(lines)


def findings(table: Table) -> list[Finding]:
    return better_findings(
        table, "H8", "demonstrations first beat demonstrations after queries", FIRST, AFTER
    ) + better_findings(
        table, "H8'", "demonstrations after queries beat no demonstration", AFTER, NONE
    )
