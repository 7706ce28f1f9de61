"""Value of "About Equal" answers: use them vs drop them and remove the query (appendix)."""

from __future__ import annotations

from typing import Any

from dempref.experiments.protocols import Protocol, easy_paper, same_as_paper
from dempref.experiments.results import Finding, Table, better_findings

NAME = "about-equal"
TITLE = 'Value of "About Equal" answers'
DOMAINS = ("lds", "driver", "tosser", "fetch")
DEFAULT_QUERIES = 25

PROTOCOLS = {
    "authors": Protocol(
        "authors",
        "dropping About Equal answers as the authors' code did it.",
        unavailable="the authors' easy-questions code has no variant that drops About Equal "
        "answers.",
    ),
    "paper": easy_paper("About Equal answers used or dropped, as the paper's appendix says."),
    "ours": same_as_paper("the paper's protocol: the learners are the comparison."),
}
"""The protocols of this experiment."""


def variants(protocol: str | None = None) -> dict[str, dict[str, Any]]:
    out = {}
    for acquisition, label in (("information", "IG"), ("volume", "VR")):
        out[f"{label} weak"] = {"acquisition": acquisition, "query": "weak"}
        out[f"{label} weak, About Equal dropped"] = {
            "acquisition": acquisition,
            "query": "weak",
            "drop_about_equal": True,
        }
    return out


def findings(table: Table) -> list[Finding]:
    out: list[Finding] = []
    for label in ("IG", "VR"):
        out += better_findings(
            table,
            "AE",
            f"using About Equal answers helps ({label})",
            f"{label} weak",
            f"{label} weak, About Equal dropped",
        )
    return out
