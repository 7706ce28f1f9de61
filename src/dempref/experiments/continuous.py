"""Information gain vs volume removal with continuous query optimization (appendix)."""

from __future__ import annotations

from typing import Any

from dempref.experiments.results import Finding, Table, better_finding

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
    return [
        better_finding(
            table,
            "H5",
            f"information gain beats volume removal ({q}, continuous)",
            f"IG {q}",
            f"VR {q}",
        )
        for q in ("strict", "weak")
    ] + [better_finding(table, "H5", "weak beats strict (IG, continuous)", "IG weak", "IG strict")]
