"""H1/H2: initializing the belief with demonstrations (paper sec. 7.1).

|D| in {0, 1, 3} demonstrations by trajectory optimization under the fixed
true weights of the paper's runs, then strict queries. Two learners:

- DemPref at full strength: information gain, and the normalized
  demonstration likelihood (a demonstration is compared with trajectories
  of the query set);
- the paper's protocol: volume removal, and the paper's unnormalized
  demonstration term.

A prior-only sweep of ``beta_D`` for both likelihoods shows how informative
one or three demonstrations are before any query; the report sets our
alignment at queries 0 / 5 / 10 / 25 beside the authors' saved runs.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from dempref.experiments.base import runs_of
from dempref.experiments.plots import alignment_figure
from dempref.experiments.results import Finding, Table, better_findings
from dempref.experiments.spec import RunSpec, Settings

NAME = "demos"
TITLE = "Initializing with demonstrations (H1, H2)"
DOMAINS = ("driver", "lunar_lander", "fetch")
DEFAULT_QUERIES = 40
DEFAULT_RUNS = 30
PAPER_RUNS = 30

LEARNERS = {
    "IG, normalized": {"acquisition": "information", "demo_likelihood": "normalized"},
    "VR, paper": {"acquisition": "volume", "demo_likelihood": "paper"},
}
"""The two learners: DemPref at full strength, and the paper's protocol."""

MAIN = "IG, normalized"
SWEEP = {"normalized": (1.0, 5.0, 20.0, 100.0), "paper": (0.02, 0.2, 1.0, 5.0)}
"""``beta_D`` values of the prior-only sweep, per likelihood."""

AUTHORS = {
    "driver": {
        0: (0.00, 0.66, 0.83, 0.93),
        1: (0.74, 0.87, 0.94, 0.97),
        3: (0.86, 0.90, 0.92, 0.95),
    },
    "lunar_lander": {
        0: (0.00, 0.53, 0.61, 0.69),
        1: (0.49, 0.66, 0.74, 0.79),
        3: (0.79, 0.81, 0.83, 0.87),
    },
    "fetch": {
        0: (0.00, 0.51, 0.74, 0.85),
        1: (0.41, 0.77, 0.82, 0.89),
        3: (0.41, 0.62, 0.71, 0.88),
    },
}
"""The authors' saved runs (8 runs each, volume removal, strict queries, their beta_D = 0.1
in their feature units and beta = 5): mean alignment at :data:`AUTHORS_QUERIES`."""
AUTHORS_QUERIES = (0, 5, 10, 25)
PAPER_MATCH = {"driver": (10, 30), "lunar_lander": (10, 35), "fetch": (10, 20)}
"""(queries of the 1-demo learner, queries the 0-demo learner needed) in the paper."""


def label(n_demos: int, learner: str) -> str:
    """The variant label of ``n_demos`` demonstrations under ``learner``."""
    plural = "s" if n_demos != 1 else ""
    if n_demos == 0:
        return f"0 demos, {learner.split(',')[0]}"
    return f"{n_demos} demo{plural}, {learner}"


def _options(n_demos: int, learner: str, **extra: Any) -> dict[str, Any]:
    options = {"query": "strict", "fixed_weights": True, "n_demos": n_demos}
    options |= LEARNERS[learner]
    if n_demos == 0:
        options.pop("demo_likelihood")
    return options | extra


def variants() -> dict[str, dict[str, Any]]:
    return {label(n, learner): _options(n, learner) for learner in LEARNERS for n in (0, 1, 3)}


def sweep_label(n_demos: int, likelihood: str, beta_demo: float) -> str:
    plural = "s" if n_demos != 1 else ""
    return f"{n_demos} demo{plural}, {likelihood}, beta_D={beta_demo:g} (prior only)"


def sweep_variants() -> dict[str, dict[str, Any]]:
    out = {}
    for likelihood, values in SWEEP.items():
        for beta_demo in values:
            for n in (1, 3):
                out[sweep_label(n, likelihood, beta_demo)] = {
                    "query": "strict",
                    "fixed_weights": True,
                    "n_demos": n,
                    "demo_likelihood": likelihood,
                    "beta_demo": beta_demo,
                }
    return out


def plan(settings: Settings) -> list[RunSpec]:
    domains = settings.domains or DOMAINS
    n_queries = settings.queries or DEFAULT_QUERIES
    runs = runs_of(sys.modules[__name__], settings)
    specs = []
    for domain in domains:
        for group, queries in ((variants(), n_queries), (sweep_variants(), 0)):
            for name, options in group.items():
                specs += [
                    RunSpec(NAME, domain, name, r, queries, tuple(sorted(options.items())))
                    for r in range(runs)
                ]
    return specs


def figures(table: Table, out: Path) -> list[Path]:
    return [
        alignment_figure(
            table,
            out / f"demos-alignment-{learner.split(',')[0].lower()}.png",
            title=f"{TITLE}: {learner} (black: the authors' 1-demo runs)",
            variants=[label(n, learner) for n in (0, 1, 3)],
            reference={d: (AUTHORS_QUERIES, AUTHORS[d][1]) for d in table.domains if d in AUTHORS},
        )
        for learner in LEARNERS
    ]


def queries_to_match(table: Table, domain: str, learner: str, at: int = 10) -> int | None:
    """Queries the 0-demo learner needs to reach the 1-demo learner's mean alignment at ``at``
    queries (``None`` if it never does within the run)."""
    one = np.nanmean(table.curves(domain, label(1, learner)), axis=0)
    zero = np.nanmean(table.curves(domain, label(0, learner)), axis=0)
    if len(one) <= at or not len(zero):
        return None
    reached = np.flatnonzero(zero >= one[at])
    return int(reached[0]) if reached.size else None


def against_authors(table: Table) -> tuple[list[str], list[str]]:
    """The side-by-side table (markdown lines), and every cell where DemPref (IG,
    normalized) does not beat the authors' saved runs."""
    lines = [
        "| domain | demos | learner | " + " | ".join(f"q{q}" for q in AUTHORS_QUERIES) + " |",
        "|---|---|---|" + "---|" * len(AUTHORS_QUERIES),
    ]
    misses = []
    for domain in table.domains:
        if domain not in AUTHORS:
            continue
        for n in (0, 1, 3):
            authors = AUTHORS[domain][n]
            lines.append(
                f"| {domain} | {n} | authors (VR, 8 runs) | "
                + " | ".join(f"{v:.2f}" for v in authors)
                + " |"
            )
            for learner in LEARNERS:
                curves = table.curves(domain, label(n, learner))
                if not curves.size:
                    continue
                mean = np.nanmean(curves, axis=0)
                error = np.nanstd(curves, axis=0, ddof=1) / np.sqrt(len(curves))
                cells = []
                for q, theirs in zip(AUTHORS_QUERIES, authors, strict=True):
                    if q >= len(mean):
                        cells.append("")
                        continue
                    ours = mean[q]
                    if n == 0 and q == 0:
                        # Nothing known yet: every learner's mean direction is the prior's, 0.
                        cells.append(f"{ours:.2f} (prior)")
                        continue
                    beaten = ours > theirs
                    cells.append(f"{ours:.2f}" + (" ✓" if beaten else ""))
                    if learner == MAIN and not beaten:
                        misses.append(
                            f"{domain}, {n} demo{'s' if n != 1 else ''}, query {q}: "
                            f"{ours:.3f} ± {error[q]:.3f} vs the authors' {theirs:.2f}"
                        )
                lines.append(f"| {domain} | {n} | {learner} | " + " | ".join(cells) + " |")
    return lines, misses


def tables(table: Table) -> str:
    side, misses = against_authors(table)
    lines = [
        "## Against the authors' saved runs",
        "",
        "Mean alignment at queries 0 / 5 / 10 / 25; ✓ marks a cell above the authors'. "
        "With no demonstration and no answer every learner is at its uniform prior "
        "(alignment 0), so those cells are not compared.",
        "",
        *side,
        "",
        f"Cells where {MAIN} does not beat the authors: " + ("none." if not misses else ""),
    ]
    lines += [f"- {m}" for m in misses]
    lines += [
        "",
        "## Queries the 0-demo learner needs to match 1 demo at 10 queries",
        "",
        "| domain | learner | measured | paper |",
        "|---|---|---|---|",
    ]
    for domain in table.domains:
        for learner in LEARNERS:
            curves = table.curves(domain, label(0, learner))
            if not curves.size:
                continue
            found = queries_to_match(table, domain, learner)
            shown = str(found) if found is not None else f"more than {curves.shape[1] - 1}"
            paper = PAPER_MATCH.get(domain, ("", ""))[1]
            lines.append(f"| {domain} | {learner} | {shown} | {paper} |")
    for n in (1, 3):
        lines += [
            "",
            f"## beta_D sweep: alignment before any query with {n} demonstration"
            + ("s" if n != 1 else ""),
            "",
            "| domain | likelihood | alignment at each beta_D | authors |",
            "|---|---|---|---|",
        ]
        for domain in table.domains:
            for likelihood, values in SWEEP.items():
                cells = []
                for beta_demo in values:
                    curves = table.curves(domain, sweep_label(n, likelihood, beta_demo))
                    if curves.size:
                        cells.append(f"{beta_demo:g}: {np.nanmean(curves[:, 0]):.2f}")
                if cells:
                    authors = AUTHORS.get(domain, {}).get(n, ("",))[0]
                    lines.append(
                        f"| {domain} | {likelihood} | " + ", ".join(cells) + f" | {authors} |"
                    )
    return "\n".join(lines)


def findings(table: Table) -> list[Finding]:
    out: list[Finding] = []
    for learner in LEARNERS:
        out += better_findings(
            table,
            "H1",
            f"one demonstration speeds up learning over none ({learner})",
            label(1, learner),
            label(0, learner),
        )
    for learner in LEARNERS:
        out += better_findings(
            table,
            "H2",
            f"three demonstrations speed up learning over one ({learner})",
            label(3, learner),
            label(1, learner),
        )
        out += better_findings(
            table,
            "H2'",
            f"three demonstrations speed up learning over none ({learner})",
            label(3, learner),
            label(0, learner),
        )
    return out
