"""H5/H6: information gain vs volume removal, strict vs weak queries (paper sec. 7.3)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dempref.experiments.plots import alignment_figure, count_bars, ratio_figure
from dempref.experiments.protocols import easy_authors, easy_paper, same_as_paper
from dempref.experiments.results import Finding, Table, better_findings, findings_from_pairs

NAME = "ig-vs-vr"
TITLE = "Information gain vs volume removal (H5, H6)"
DOMAINS = ("lds", "driver", "tosser", "fetch")
DEFAULT_QUERIES = 25
DEFAULT_RUNS = 30
EARLY = 5
"""The "early stages" of the paper's wrong-answer figure: the first queries."""

PROTOCOLS = {
    "authors": easy_authors(
        "information gain against volume removal as the authors' easy-questions code ran it."
    ),
    "paper": easy_paper("information gain against volume removal as the paper describes it."),
    "ours": same_as_paper(
        "our learners are the paper's here: the four variants are the "
        "comparison, and where the paper is silent we use our own choices."
    ),
}
"""The protocols of this experiment."""


def variants(protocol: str | None = None) -> dict[str, dict[str, Any]]:
    return {
        f"{label} {query}": {"acquisition": acquisition, "query": query}
        for acquisition, label in (("information", "IG"), ("volume", "VR"))
        for query in ("strict", "weak")
    }


def figures(table: Table, out: Path) -> list[Path]:
    return [
        alignment_figure(table, out / "ig-vs-vr-alignment.png", title=TITLE),
        count_bars(
            table, out / "ig-vs-vr-answers.png", title="Wrong and About Equal answers per run"
        ),
        ratio_figure(
            table, out / "ig-vs-vr-wrong-ratio.png", title="Wrong-answer ratio per query index"
        ),
    ]


def _wrong(table: Table, domain: str, variant: str, last: int | None = None) -> np.ndarray:
    """Each run's wrong answers over queries 1..``last`` (all by default)."""
    curves = table.curves(domain, variant, "wrong")
    stop = None if last is None else last + 1
    return np.nansum(curves[:, 1:stop], axis=1) if curves.size else np.zeros(0)


def _about_equal(table: Table, domain: str, variant: str) -> np.ndarray:
    curves = table.curves(domain, variant, "about_equal")
    return np.nansum(curves[:, 1:], axis=1) if curves.size else np.zeros(0)


def _fewer(
    table: Table, hypothesis: str, claim: str, fewer: str, more: str, count: Any, what: str
) -> list[Finding]:
    """Findings that variant ``fewer`` has a lower per-run ``count`` than ``more``."""
    pairs = {}
    for domain in table.domains:
        a, b = count(table, domain, more), count(table, domain, fewer)
        if a.size and a.size == b.size:
            pairs[domain] = (a, b)
    return findings_from_pairs(
        hypothesis, claim, pairs, what=f"{what} per run, {more} vs {fewer}", digits=2
    )


def every_query_table(table: Table) -> str:
    """For each domain and query type: at how many query numbers IG's mean beats VR's."""
    lines = [
        "| domain | query type | IG > VR at query numbers | first query where not |",
        "|---|---|---|---|",
    ]
    for domain in table.domains:
        for query in ("strict", "weak"):
            ig = np.nanmean(table.curves(domain, f"IG {query}"), axis=0)
            vr = np.nanmean(table.curves(domain, f"VR {query}"), axis=0)
            if not ig.size or not vr.size:
                continue
            wins = ig[1:] > vr[1:]
            first = "none" if wins.all() else str(int(np.argmin(wins)) + 1)
            lines.append(f"| {domain} | {query} | {int(wins.sum())} / {len(wins)} | {first} |")
    return "\n".join(lines)


def tables(table: Table) -> str:
    lines = [
        "## Information gain against volume removal at every query count",
        "",
        every_query_table(table),
        "",
        "## Wrong answers per run (mean)",
        "",
        "| domain | " + " | ".join(table.variants) + " |",
        "|---|" + "---|" * len(table.variants),
    ]
    for domain in table.domains:
        cells = [
            f"{_wrong(table, domain, v).mean():.2f}" if _wrong(table, domain, v).size else ""
            for v in table.variants
        ]
        lines.append(f"| {domain} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def findings(table: Table) -> list[Finding]:
    out = better_findings(
        table,
        "H5",
        "information gain learns faster than volume removal (strict queries)",
        "IG strict",
        "VR strict",
    )
    out += better_findings(
        table,
        "H5",
        "information gain learns faster than volume removal (weak queries)",
        "IG weak",
        "VR weak",
    )
    out += better_findings(
        table, "H5/H6", "weak queries learn faster than strict (IG)", "IG weak", "IG strict"
    )
    out += better_findings(
        table,
        "H5 (figure)",
        "weak queries help volume removal (VR weak learns faster than VR strict)",
        "VR weak",
        "VR strict",
    )
    for query in ("strict", "weak"):
        out += _fewer(
            table,
            "H6",
            f"information gain gets fewer wrong answers than volume removal ({query})",
            f"IG {query}",
            f"VR {query}",
            _wrong,
            "wrong answers",
        )
        out += _fewer(
            table,
            "H6 (figure)",
            f"information gain gets fewer wrong answers in the first {EARLY} queries ({query})",
            f"IG {query}",
            f"VR {query}",
            lambda t, d, v: _wrong(t, d, v, EARLY),
            f"wrong answers in queries 1..{EARLY}",
        )
    out += _fewer(
        table,
        "H6 (figure)",
        "information gain gets fewer About Equal answers than volume removal",
        "IG weak",
        "VR weak",
        _about_equal,
        "About Equal answers",
    )
    for acquisition in ("IG", "VR"):
        out += _fewer(
            table,
            "H6 (text)",
            f"weak queries get fewer wrong answers than strict ({acquisition})",
            f"{acquisition} weak",
            f"{acquisition} strict",
            _wrong,
            "wrong answers",
        )
    return out
