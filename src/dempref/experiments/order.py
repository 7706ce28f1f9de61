"""H8: the order of information sources (demonstrations first, Theorem 2)."""

from __future__ import annotations

from typing import Any

from dempref.experiments.results import Finding, Table, better_finding

NAME = "order"
TITLE = "Order of information sources (H8)"
DOMAINS = ("lds", "driver", "tosser", "fetch")
DEFAULT_QUERIES = 15
BETA_DEMO = 0.2


def variants() -> dict[str, dict[str, Any]]:
    common = {
        "acquisition": "information",
        "query": "weak",
        "beta_demo": BETA_DEMO,
        "demo_source": "best-in-set",
    }
    return {
        "demo first": common | {"n_demos": 1},
        "demo after queries": common | {"n_demos": 1, "demo_after": True},
        "no demo": common | {"n_demos": 0},
    }


def findings(table: Table) -> list[Finding]:
    return [
        better_finding(
            table,
            "H8",
            "demonstrations first beat demonstrations after queries",
            "demo first",
            "demo after queries",
        ),
        better_finding(
            table,
            "H8",
            "demonstrations after queries beat no demonstration",
            "demo after queries",
            "no demo",
        ),
    ]
