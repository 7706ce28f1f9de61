"""Strict vs weak with known delta vs weak with delta learned jointly (appendix)."""

from __future__ import annotations

from typing import Any

from dempref.experiments.results import Finding, Table, better_findings

NAME = "unknown-delta"
TITLE = "Unknown minimum perceivable difference (delta ~ U[0, 2] per user)"
DOMAINS = ("lds", "driver", "tosser", "fetch")
DEFAULT_QUERIES = 25

_TRUE_DELTA = (0.0, 2.0)


def variants() -> dict[str, dict[str, Any]]:
    common = {"acquisition": "information", "random_delta": _TRUE_DELTA}
    return {
        "IG strict": common | {"query": "strict"},
        "IG weak, known delta": common | {"query": "weak", "known_delta": True},
        "IG weak, learned delta": common | {"query": "weak", "learn": ("delta",)},
    }


def findings(table: Table) -> list[Finding]:
    return better_findings(
        table, "δ", "knowing delta helps", "IG weak, known delta", "IG weak, learned delta"
    ) + better_findings(
        table,
        "δ",
        "weak queries beat strict even with delta unknown",
        "IG weak, learned delta",
        "IG strict",
    )
