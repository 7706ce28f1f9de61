"""Information gain vs volume removal with continuous query optimization (appendix)."""

from __future__ import annotations

from typing import Any

from dempref.experiments.protocols import Protocol, easy_paper, same_as_paper
from dempref.experiments.results import Finding, Table, better_findings

NAME = "continuous"
TITLE = "Continuous query optimization: information gain vs volume removal"
DOMAINS = ("lds", "driver", "tosser")
DEFAULT_QUERIES = 15

PROTOCOLS = {
    "authors": Protocol(
        "authors",
        "continuous queries as the authors' code ran them.",
        unavailable="the continuous path of the authors' easy-questions code is commented out "
        "in its released version; what ran for the paper cannot be confirmed.",
    ),
    "paper": easy_paper(
        "continuous queries as the paper's appendix describes them.", runs=16, queries=15
    ),
    "ours": same_as_paper("the paper's protocol: the learners are the comparison."),
}
"""The protocols of this experiment."""


def variants(protocol: str | None = None) -> dict[str, dict[str, Any]]:
    return {
        f"{label} {query}": {"acquisition": acquisition, "query": query, "continuous": True}
        for acquisition, label in (("information", "IG"), ("volume", "VR"))
        for query in ("strict", "weak")
    }


def findings(table: Table) -> list[Finding]:
    out: list[Finding] = []
    for q in ("strict", "weak"):
        out += better_findings(
            table,
            "H5",
            f"information gain beats volume removal ({q}, continuous)",
            f"IG {q}",
            f"VR {q}",
        )
    return out + better_findings(
        table, "H5/H6", "weak beats strict (IG, continuous)", "IG weak", "IG strict"
    )
