"""H5/H6: information gain vs volume removal, strict vs weak queries (paper sec. 7.3)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dempref.experiments.plots import alignment_figure, count_bars, ratio_figure
from dempref.experiments.results import Finding, Table, better_findings, findings_from_pairs

NAME = "ig-vs-vr"
TITLE = "Information gain vs volume removal (H5, H6)"
DOMAINS = ("lds", "driver", "tosser", "fetch")
DEFAULT_QUERIES = 25
DEFAULT_RUNS = 30


def variants() -> dict[str, dict[str, Any]]:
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


def _wrong(table: Table, domain: str, variant: str) -> np.ndarray:
    curves = table.curves(domain, variant, "wrong")
    return np.nansum(curves[:, 1:], axis=1) if curves.size else np.zeros(0)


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
    for query in ("strict", "weak"):
        pairs = {}
        for domain in table.domains:
            ig, vr = _wrong(table, domain, f"IG {query}"), _wrong(table, domain, f"VR {query}")
            if ig.size and ig.size == vr.size:
                pairs[domain] = (vr, ig)
        out += findings_from_pairs(
            "H6",
            f"information gain gets fewer wrong answers than volume removal ({query})",
            pairs,
            what=f"wrong answers per run, VR {query} vs IG {query}",
            digits=2,
        )
    return out
