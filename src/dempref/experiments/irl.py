"""H3/H4 in simulation: DemPref (1 demonstration + 15 queries) vs Bayesian IRL (5
demonstrations), trained on Fetch and evaluated on the Fetch test variant (moved obstacle
and goal): alignment, and the true reward of the trajectory each learned reward produces
in the test variant."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dempref.experiments.common import (
    make_row,
    make_user,
    query_set_for,
    sampler_for,
    teach,
)
from dempref.experiments.results import Finding, Table, paired_comparison
from dempref.experiments.spec import RunSpec, Settings
from dempref.metrics import alignment

NAME = "irl"
TITLE = "DemPref vs Bayesian IRL, evaluated on the Fetch test variant (H3, H4)"
DOMAINS = ("fetch",)
DEFAULT_QUERIES = 15
BETA_DEMO = 1.0
DEMPREF, IRL = "DemPref (1 demo + queries)", "Bayesian IRL (5 demos)"
TEST_DOMAIN = {"fetch": "fetch_test"}


def variants() -> dict[str, dict[str, Any]]:
    return {DEMPREF: {"n_demos": 1}, IRL: {"n_demos": 5}}


def _test_reward(
    domain: str, estimate: np.ndarray, true_weights: np.ndarray, rng: np.random.Generator
) -> float:
    """True reward, in the test variant, of the trajectory optimized under ``estimate``."""
    from dempref.domains import make
    from dempref.trajopt import budget_for, optimize_trajectory

    name = TEST_DOMAIN.get(domain, domain)
    env = make(name)
    try:
        found = optimize_trajectory(env, estimate, rng=rng, max_evaluations=budget_for(env))
        return float(true_weights @ found.features)
    finally:
        env.close()


def run(spec: RunSpec, settings: Settings) -> list[dict[str, Any]]:
    _, _, learner_seed, _ = spec.seeds(settings.seed)
    rng = np.random.default_rng(learner_seed)
    if spec.variant == DEMPREF:
        taught = teach(
            spec,
            settings,
            acquisition="information",
            query="weak",
            fixed_weights=True,
            n_demos=1,
            beta_demo=BETA_DEMO,
        )
        rows, samples, weights = taught.rows, taught.samples, taught.user.person.weights
    else:
        from dempref.irl import bayesian_irl

        query_set = query_set_for(spec.domain, settings)
        user = make_user(spec, settings, query_set, query="weak", fixed_weights=True, n_demos=5)
        weights = user.person.weights
        samples = bayesian_irl(
            user.demonstrations,
            query_set.trajectory_features,
            beta=BETA_DEMO,
            settings=sampler_for(settings),
            rng=rng,
        )
        rows = [make_row(spec, 0, alignment=alignment(weights, samples))]
    rows[-1]["test_reward"] = _test_reward(spec.domain, samples.mean_direction(), weights, rng)
    return rows


def plan(settings: Settings) -> list[RunSpec]:
    import sys

    from dempref.experiments.base import runs_of

    n_queries = settings.queries or DEFAULT_QUERIES
    return [
        RunSpec(
            NAME,
            domain,
            label,
            r,
            n_queries if label == DEMPREF else 0,
            tuple(sorted(options.items())),
        )
        for domain in settings.domains or DOMAINS
        for label, options in variants().items()
        for r in range(runs_of(sys.modules[__name__], settings))
    ]


def _finals(table: Table, domain: str, variant: str, column: str) -> np.ndarray:
    curves = table.curves(domain, variant, column)
    if not curves.size:
        return np.zeros(0)
    return np.array(
        [row[np.isfinite(row)][-1] if np.isfinite(row).any() else np.nan for row in curves]
    )


def figures(table: Table, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(8, 3.4))
    for ax, column, label in zip(
        axes,
        ("alignment", "test_reward"),
        ("final alignment", "true reward in the test variant"),
        strict=True,
    ):
        for domain in table.domains:
            values = [_finals(table, domain, v, column) for v in (DEMPREF, IRL)]
            means = [np.nanmean(v) if v.size else 0 for v in values]
            errs = [np.nanstd(v, ddof=1) / np.sqrt(len(v)) if len(v) > 1 else 0 for v in values]
            bars = ax.bar(["DemPref", "Bayesian IRL"], means, yerr=errs, capsize=4)
            ax.bar_label(bars, fmt="%.2f", fontsize=8)
        ax.set_title(label)
    fig.suptitle(TITLE, fontsize=9)
    fig.tight_layout()
    path = out / "irl.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


def tables(table: Table) -> str:
    lines = [
        "## Final alignment and test-variant reward",
        "",
        "| domain | variant | alignment | true reward in test variant |",
        "|---|---|---|---|",
    ]
    for domain in table.domains:
        for variant in (DEMPREF, IRL):
            a, r = (
                _finals(table, domain, variant, "alignment"),
                _finals(table, domain, variant, "test_reward"),
            )
            if a.size:
                lines.append(
                    f"| {domain} | {variant} | {np.nanmean(a):.3f} | {np.nanmean(r):.3f} |"
                )
    return "\n".join(lines)


def findings(table: Table) -> list[Finding]:
    out = []
    for hypothesis, column, claim in (
        ("H3", "alignment", "DemPref learns a reward closer to the user's than Bayesian IRL"),
        ("H4", "test_reward", "DemPref's reward generalizes better to the test variant"),
    ):
        parts, supported = [], True
        for domain in table.domains:
            a, b, p = paired_comparison(
                _finals(table, domain, DEMPREF, column), _finals(table, domain, IRL, column)
            )
            supported &= a > b
            parts.append(f"{domain}: {a:.3f} vs {b:.3f} (paired t, p = {p:.3g})")
        out.append(Finding(hypothesis, claim, bool(supported and parts), "; ".join(parts)))
    return out
