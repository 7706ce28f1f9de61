"""H1/H2: initializing the belief with demonstrations (paper sec. 7.1).

|D| in {0, 1, 3} demonstrations by trajectory optimization under the fixed
true weights of DOMAINS.md, then strict queries by volume removal. Because
beta_D depends on the feature scale (SPEC.md), a sweep of beta_D with one
demonstration and no query shows which value matches the authors' saved
alignment before any query (Driver .74, Lander .49, Fetch .41).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from dempref.experiments.base import runs_of
from dempref.experiments.plots import alignment_figure
from dempref.experiments.results import Finding, Table, better_finding
from dempref.experiments.spec import RunSpec, Settings

NAME = "demos"
TITLE = "Initializing with demonstrations (H1, H2)"
DOMAINS = ("driver", "lunar_lander", "fetch")
DEFAULT_QUERIES = 40
PAPER_RUNS = 8
BETA_DEMO = 1.0
"""beta_D of the main variants (features of order one; see the sweep in the report)."""
SWEEP = (0.02, 0.2, 1.0, 5.0)
PAPER_MATCH = {"driver": (10, 30), "lunar_lander": (10, 35), "fetch": (10, 20)}
"""(queries of the 1-demo learner, queries the 0-demo learner needed) in the paper."""
AUTHORS_PRIOR = {"driver": 0.74, "lunar_lander": 0.49, "fetch": 0.41}


def _common(n_demos: int, beta_demo: float) -> dict[str, Any]:
    return {
        "acquisition": "volume",
        "query": "strict",
        "fixed_weights": True,
        "n_demos": n_demos,
        "beta_demo": beta_demo,
    }


def variants() -> dict[str, dict[str, Any]]:
    return {f"{n} demo{'s' if n != 1 else ''}": _common(n, BETA_DEMO) for n in (0, 1, 3)}


def sweep_variants() -> dict[str, dict[str, Any]]:
    return {f"1 demo, beta_D={b:g} (prior only)": _common(1, b) for b in SWEEP}


def plan(settings: Settings) -> list[RunSpec]:
    domains = settings.domains or DOMAINS
    n_queries = settings.queries or DEFAULT_QUERIES
    runs = runs_of(sys.modules[__name__], settings)
    specs = []
    for domain in domains:
        for group, queries in ((variants(), n_queries), (sweep_variants(), 0)):
            for label, options in group.items():
                specs += [
                    RunSpec(NAME, domain, label, r, queries, tuple(sorted(options.items())))
                    for r in range(runs)
                ]
    return specs


def figures(table: Table, out: Path) -> list[Path]:
    return [
        alignment_figure(table, out / "demos-alignment.png", title=TITLE, variants=list(variants()))
    ]


def queries_to_match(table: Table, domain: str, at: int = 10) -> int | None:
    """Queries the 0-demo learner needs to reach the 1-demo learner's mean alignment at ``at``
    queries (``None`` if it never does within the run)."""
    one = np.nanmean(table.curves(domain, "1 demo"), axis=0)
    zero = np.nanmean(table.curves(domain, "0 demos"), axis=0)
    if len(one) <= at or not len(zero):
        return None
    reached = np.flatnonzero(zero >= one[at])
    return int(reached[0]) if reached.size else None


def tables(table: Table) -> str:
    lines = [
        "## Queries the 0-demo learner needs to match 1 demo at 10 queries",
        "",
        "| domain | measured | paper |",
        "|---|---|---|",
    ]
    for domain in table.domains:
        found = queries_to_match(table, domain)
        length = table.curves(domain, "0 demos").shape[1] - 1
        shown = str(found) if found is not None else f"more than {length}"
        lines.append(f"| {domain} | {shown} | {PAPER_MATCH.get(domain, ('', ''))[1]} |")
    lines += [
        "",
        "## beta_D sweep: alignment before any query with one demonstration",
        "",
        "| domain | " + " | ".join(f"beta_D={b:g}" for b in SWEEP) + " | authors |",
        "|---|" + "---|" * (len(SWEEP) + 1),
    ]
    for domain in table.domains:
        cells = []
        for label in sweep_variants():
            curves = table.curves(domain, label)
            cells.append(f"{np.nanmean(curves[:, 0]):.2f}" if curves.size else "")
        lines.append(f"| {domain} | " + " | ".join(cells) + f" | {AUTHORS_PRIOR.get(domain, '')} |")
    return "\n".join(lines)


def findings(table: Table) -> list[Finding]:
    return [
        better_finding(
            table, "H1", "one demonstration speeds up learning over none", "1 demo", "0 demos"
        ),
        better_finding(
            table, "H2", "three demonstrations speed up learning over none", "3 demos", "0 demos"
        ),
    ]
