"""Information gain vs volume removal with continuous query optimization (appendix)."""

from __future__ import annotations

from typing import Any

from dempref.experiments.results import Finding, Table, better_findings

NAME = "continuous"
TITLE = "Continuous query optimization: information gain vs volume removal"
DOMAINS = ("lds", "driver", "tosser")
DEFAULT_QUERIES = 15


def variants() -> dict[str, dict[str, Any]]:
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
