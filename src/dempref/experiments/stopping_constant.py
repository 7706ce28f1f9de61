"""Optimal stopping with a query-independent cost (appendix); see :mod:`.stopping`."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from dempref.experiments import stopping
from dempref.experiments.plots import stopping_figure
from dempref.experiments.protocols import easy_authors, easy_paper, same_as_paper
from dempref.experiments.results import Finding, Table
from dempref.experiments.spec import RunSpec, Settings

NAME = "stopping-constant"
TITLE = "Optimal stopping, query-independent cost"
DOMAINS = stopping.DOMAINS
DEFAULT_QUERIES = stopping.DEFAULT_QUERIES


PROTOCOLS = {
    "authors": easy_authors(
        "the query-independent cost as the authors' easy-questions code ran it (its loop asks "
        "a query only while the best information gain exceeds ε); ε tuned by the paper's rule, "
        "which is in neither repository.",
        runs=16,
        queries=30,
    ),
    "paper": easy_paper(
        "the query-independent cost as the paper's appendix describes it.", runs=16, queries=30
    ),
    "ours": same_as_paper("the paper's protocol: the cost is the comparison itself."),
}
"""The protocols of this experiment."""


def variants(protocol: str | None = None) -> dict[str, dict[str, Any]]:
    return {label: stopping._options("constant") for label in (stopping.TUNING, stopping.TEST)}


def plan(settings: Settings) -> list[RunSpec]:
    return stopping.plan_for(NAME, "constant", settings, sys.modules[__name__])


def figures(table: Table, out: Path) -> list[Path]:
    results = stopping.analyse(table)
    curves = {d: {"test users": r["rewards"]} for d, r in results.items()}
    return [
        stopping_figure(
            curves, {d: r["stops"] for d, r in results.items()}, out / f"{NAME}.png", title=TITLE
        )
    ]


tables = stopping.tables


def findings(table: Table) -> list[Finding]:
    return stopping.findings(table)
