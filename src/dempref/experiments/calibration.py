"""Calibrating the simulated users: which rationality ``beta`` matches the authors' runs.

Two sweeps over ``beta`` (the simulated user's, and the learner's model of it):

- the 0-demonstration learner of the ``demos`` experiment (strict queries by
  volume removal, the paper's fixed weights) in Driver, Lunar Lander and Fetch,
  whose alignment at queries 5 / 10 / 25 is set beside the authors' saved runs;
- the four learners of ``ig-vs-vr`` (information gain and volume removal,
  strict and weak queries) with random users, to show how every comparison
  moves with ``beta``.

It is a reported sweep: no default rests on it. The authors' saved runs were made with
a user who never errs and a hinge likelihood (the ``demos`` experiment's ``authors``
protocol runs exactly that), so a softmax user's ``beta`` that comes close to their
curves is a resemblance, not their setting.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from dempref.experiments import demos, ig_vs_vr
from dempref.experiments.base import runs_of
from dempref.experiments.plots import alignment_figure
from dempref.experiments.results import Finding, Table, mean_se
from dempref.experiments.spec import RunSpec, Settings

NAME = "calibration"
TITLE = "Calibrating the simulated users' rationality beta"
DOMAINS = ("lds", "driver", "lunar_lander", "tosser", "fetch")
DEFAULT_QUERIES = 25
DEFAULT_RUNS = 16
BETAS = (1.0, 2.0, 5.0)
PAPER_DOMAINS = tuple(demos.AUTHORS)
SWEEP_DOMAINS = ig_vs_vr.DOMAINS
COMPARED = (5, 10, 25)
"""Query numbers compared with the authors (at 0 both are 0 by construction)."""


def paper_label(beta: float) -> str:
    return f"beta={beta:g}: 0 demos, VR strict (paper's weights)"


def sweep_label(beta: float, variant: str) -> str:
    return f"beta={beta:g}: {variant}"


def variants(protocol: str | None = None) -> dict[str, dict[str, Any]]:
    out = {}
    for beta in BETAS:
        out[paper_label(beta)] = {
            "acquisition": "volume",
            "query": "strict",
            "fixed_weights": True,
            "beta": beta,
        }
        for name, options in ig_vs_vr.variants().items():
            out[sweep_label(beta, name)] = options | {"beta": beta}
    return out


def plan(settings: Settings) -> list[RunSpec]:
    domains = settings.domains or DOMAINS
    n_queries = settings.queries or DEFAULT_QUERIES
    runs = runs_of(sys.modules[__name__], settings)
    specs = []
    for domain in domains:
        for name, options in variants().items():
            paper = name.endswith("(paper's weights)")
            if (paper and domain not in PAPER_DOMAINS) or (
                not paper and domain not in SWEEP_DOMAINS
            ):
                continue
            specs += [
                RunSpec(NAME, domain, name, r, n_queries, tuple(sorted(options.items())))
                for r in range(runs)
            ]
    return specs


def distances(table: Table) -> dict[float, dict[str, float]]:
    """Per beta and paper domain: root-mean-square distance of the mean curve to the
    authors' at :data:`COMPARED`."""
    out: dict[float, dict[str, float]] = {}
    for beta in BETAS:
        for domain in table.domains:
            if domain not in demos.AUTHORS:
                continue
            curves = table.curves(domain, paper_label(beta))
            if not curves.size or curves.shape[1] <= max(COMPARED):
                continue
            mean = np.nanmean(curves, axis=0)
            authors = dict(zip(demos.AUTHORS_QUERIES, demos.AUTHORS[domain][0], strict=True))
            gaps = [mean[q] - authors[q] for q in COMPARED]
            out.setdefault(beta, {})[domain] = float(np.sqrt(np.mean(np.square(gaps))))
    return out


def best_beta(table: Table) -> float | None:
    """The beta whose 0-demonstration curves are closest to the authors' over the domains."""
    found = {b: np.mean(list(d.values())) for b, d in distances(table).items() if d}
    return min(found, key=found.get) if found else None


def figures(table: Table, out: Path) -> list[Path]:
    paths = []
    paper = [d for d in table.domains if d in PAPER_DOMAINS]
    if paper:
        paths.append(
            alignment_figure(
                table,
                out / "calibration-paper.png",
                title="0 demonstrations, VR strict: beta against the authors' runs (black)",
                variants=[paper_label(b) for b in BETAS],
                domains=paper,
                reference={d: (demos.AUTHORS_QUERIES, demos.AUTHORS[d][0]) for d in paper},
            )
        )
    swept = [d for d in table.domains if d in SWEEP_DOMAINS]
    if swept:
        paths.append(
            alignment_figure(
                table,
                out / "calibration-ig-vs-vr.png",
                title="Information gain vs volume removal at each beta",
                variants=[sweep_label(b, v) for b in BETAS for v in ig_vs_vr.variants()],
                domains=swept,
            )
        )
    return paths


def tables(table: Table) -> str:
    lines = [
        "## 0 demonstrations against the authors' saved runs",
        "",
        "Mean alignment ± s.e. at queries 5 / 10 / 25; *distance*: root-mean-square "
        "difference from the authors' at those three queries.",
        "",
        "| domain | beta | q5 | q10 | q25 | distance |",
        "|---|---|---|---|---|---|",
    ]
    found = distances(table)
    for domain in table.domains:
        if domain not in demos.AUTHORS:
            continue
        authors = dict(zip(demos.AUTHORS_QUERIES, demos.AUTHORS[domain][0], strict=True))
        lines.append(
            f"| {domain} | authors (8 runs) | "
            + " | ".join(f"{authors[q]:.2f}" for q in COMPARED)
            + " | |"
        )
        for beta in BETAS:
            curves = table.curves(domain, paper_label(beta))
            if not curves.size:
                continue
            mean, se = mean_se(curves)
            cells = [f"{mean[q]:.2f} ± {se[q]:.2f}" if q < len(mean) else "" for q in COMPARED]
            distance = found.get(beta, {}).get(domain)
            shown = f"{distance:.3f}" if distance is not None else ""
            lines.append(f"| {domain} | {beta:g} | " + " | ".join(cells) + f" | {shown} |")
    chosen = best_beta(table)
    if chosen is not None:
        means = {b: np.mean(list(d.values())) for b, d in found.items() if d}
        lines += [
            "",
            "Mean distance over the domains: "
            + ", ".join(f"beta = {b:g}: {m:.3f}" for b, m in sorted(means.items()))
            + f". Closest: **beta = {chosen:g}**.",
        ]
    lines += [
        "",
        "## Information gain vs volume removal at each beta",
        "",
        "Mean alignment over queries 1..25 (± s.e. over runs).",
        "",
        "| domain | beta | " + " | ".join(ig_vs_vr.variants()) + " |",
        "|---|---|" + "---|" * len(ig_vs_vr.variants()),
    ]
    for domain in table.domains:
        if domain not in SWEEP_DOMAINS:
            continue
        for beta in BETAS:
            cells = []
            for variant in ig_vs_vr.variants():
                curves = table.curves(domain, sweep_label(beta, variant))
                if not curves.size:
                    cells.append("")
                    continue
                per_run = np.nanmean(curves[:, 1:], axis=1)
                se = per_run.std(ddof=1) / np.sqrt(len(per_run)) if len(per_run) > 1 else 0.0
                cells.append(f"{per_run.mean():.3f} ± {se:.3f}")
            lines.append(f"| {domain} | {beta:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def findings(table: Table) -> list[Finding]:
    return []
