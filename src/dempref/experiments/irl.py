"""H3/H4 in simulation: DemPref vs Bayesian IRL, trained on Fetch and evaluated on the
Fetch test variant (moved obstacle and goal).

The arms, as in the paper's study: DemPref with one demonstration and 15 strict queries
chosen by volume removal; Bayesian IRL with five demonstrations. A third arm is DemPref
at full strength (15 weak queries by information gain). Every arm weighs demonstrations
by the same normalized likelihood over the same trajectories and ``beta_D``. Measures:
alignment, and the true reward, in the test variant, of the trajectory each learned
reward makes the robot execute.

The paper's H3 is about the task success users rated: in simulation it becomes "the robot
trained by DemPref does better in the test variant" (the true reward there); alignment is
reported as a measure of our own. H4 (which system participants prefer to train with) is a
preference of people that simulated users cannot have: it is listed, not tested.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

from dempref.core.belief import DEFAULT_BETA_DEMO
from dempref.core.metrics import alignment
from dempref.experiments.common import (
    learner_spec,
    make_row,
    make_user,
    query_set_for,
    sampler_for,
    teach,
)
from dempref.experiments.protocols import OURS, PAPER, Protocol, Source
from dempref.experiments.results import Finding, Table, findings_from_pairs
from dempref.experiments.spec import RunSpec, Settings
from dempref.experiments.verdicts import NOT_TESTED
from dempref.learner import DEFAULT_NORMALIZER_SIZE, NORMALIZER_SEED

NAME = "irl"
REWARDS = ("linear",)
"""The sweep's reward models (``--reward``) this experiment takes; ``REWARD_NOTE`` says why."""
REWARD_NOTE = "its IRL baseline and the robot it trains in the test variant use linear weights"
TITLE = "DemPref vs Bayesian IRL, evaluated on the Fetch test variant (H3, H4)"
DOMAINS = ("fetch",)
DEFAULT_QUERIES = 15
DEMPREF, IRL = "DemPref (1 demo + 15 VR queries)", "Bayesian IRL (5 demos)"
FULL = "DemPref (1 demo + 15 IG weak queries)"
ARMS = (DEMPREF, IRL, FULL)
TEST_DOMAIN = {"fetch": "fetch_test"}
N_TEST_RESTARTS = 4
"""Independent trajectory optimizations in the test variant; the robot executes the one its
learned reward rates best (one optimization alone sometimes stops in a worse basin)."""
TEST_EVALUATIONS: int | None = 1000
"""Rollouts of each of those optimizations (``None``: the domain's default budget). Half of
Fetch's default, so that the four restarts of a run cost what two full optimizations would
(about 80 s of a core); the report's *optimizer missed* column says when that was short."""


PROTOCOLS = {
    "authors": Protocol(
        "authors",
        "DemPref against Bayesian IRL as the authors ran it.",
        unavailable="the paper's H3 and H4 come from a user study with people; the authors' "
        "code has no simulated version of it (dempref's study mode runs it with people).",
    ),
    "paper": Protocol(
        "paper",
        "the study's arms with simulated users as the paper's text describes them.",
        settings={"beta": 1.0, "demo_likelihood": "paper", "beta_demo": 0.02},
        table=(
            Source(
                "simulated user",
                "softmax, β = 1, the hand-tuned Fetch weights",
                f"{PAPER} (the study had people)",
            ),
            Source(
                "DemPref",
                "1 demonstration + 15 strict queries by volume removal, the "
                "paper's demonstration term with β_D = 0.02",
                PAPER,
            ),
            Source(
                "Bayesian IRL",
                "5 demonstrations, the Boltzmann likelihood normalized over "
                "1,000 trajectories, β_D = 5",
                OURS + " (the paper does not give it)",
            ),
            Source(
                "evaluation",
                "the true reward, in the test variant, of the trajectory the "
                "learned reward makes the robot execute (task success)",
                PAPER,
            ),
        ),
    ),
    "ours": Protocol(
        "ours",
        "the same arms with the library's demonstration likelihood.",
        settings={"beta": 1.0, "demo_likelihood": "normalized"},
        table=(
            Source("simulated user", "softmax, β = 1, the hand-tuned Fetch weights", PAPER),
            Source(
                "demonstration term",
                "normalized over 1,000 trajectories, the library's default β_D, for every arm",
                OURS,
            ),
            Source("evaluation", "test-variant reward, and (ours only) alignment", OURS),
        ),
    ),
}
"""The protocols of this experiment."""


def variants(protocol: str | None = None) -> dict[str, dict[str, Any]]:
    return {DEMPREF: {"n_demos": 1}, IRL: {"n_demos": 5}, FULL: {"n_demos": 1}}


def _optimize(env: Any, weights: np.ndarray, seed: np.random.SeedSequence) -> list[np.ndarray]:
    """Features of :data:`N_TEST_RESTARTS` optimized trajectories under ``weights``."""
    from dempref.domains.trajopt import budget_for, optimize_trajectory

    return [
        optimize_trajectory(
            env,
            weights,
            rng=np.random.default_rng(child),
            max_evaluations=TEST_EVALUATIONS or budget_for(env),
        ).features
        for child in seed.spawn(N_TEST_RESTARTS)
    ]


def test_rewards(
    domain: str, estimate: np.ndarray, true_weights: np.ndarray, seed: np.random.SeedSequence
) -> dict[str, float]:
    """In the test variant: the true reward of the trajectory the learned reward picks (the
    best under ``estimate`` of the restarts), the best true reward among the restarts, and
    whether the learned reward rates the true optimum (optimized under ``true_weights``)
    above its own pick — if it does, a low reward is the optimizer's fault, not the reward's."""
    from dempref.domains import make

    env = make(TEST_DOMAIN.get(domain, domain))
    try:
        found = np.stack(_optimize(env, estimate, seed))
    finally:
        env.close()
    pick = found[int(np.argmax(found @ estimate))]
    optimum = np.asarray(_true_optimum(domain, tuple(true_weights)))
    return {
        "test_reward": float(true_weights @ pick),
        "test_reward_best_restart": float((found @ true_weights).max()),
        "test_optimum": float(true_weights @ optimum),
        "optimizer_missed": int(estimate @ optimum > estimate @ pick),
    }


@functools.lru_cache(maxsize=4)
def _true_optimum(domain: str, true_weights: tuple[float, ...]) -> tuple[float, ...]:
    """Features of the best trajectory in the test variant under the true weights."""
    from dempref.domains import make

    weights = np.asarray(true_weights)
    env = make(TEST_DOMAIN.get(domain, domain))
    try:
        found = np.stack(_optimize(env, weights, np.random.SeedSequence(0)))
    finally:
        env.close()
    return tuple(found[int(np.argmax(found @ weights))])


def run(spec: RunSpec, settings: Settings) -> list[dict[str, Any]]:
    _, _, learner_seed, _ = spec.seeds(settings.seed)
    rng = np.random.default_rng(learner_seed)
    if spec.variant in (DEMPREF, FULL):
        full = spec.variant == FULL
        taught = teach(
            spec,
            settings,
            acquisition="information" if full else "volume",
            query="weak" if full else "strict",
            fixed_weights=True,
            n_demos=1,
        )
        rows, samples, weights = taught.rows, taught.samples, taught.user.person.weights
    else:
        from dempref.core.irl import bayesian_irl

        query_set = query_set_for(spec.domain, settings)
        user = make_user(
            spec,
            settings,
            query_set,
            learner_spec(settings, query="strict"),
            fixed_weights=True,
            n_demos=5,
        )
        weights = user.person.weights
        # Bayesian IRL's likelihood is the normalized one whatever the DemPref arms use; its
        # beta_D is the sweep's only when that is a normalized likelihood's.
        beta = settings.beta_demo if settings.demo_likelihood == "normalized" else None
        samples = bayesian_irl(
            user.demonstrations,
            query_set.reference_trajectories(DEFAULT_NORMALIZER_SIZE, rng=NORMALIZER_SEED),
            beta=beta or DEFAULT_BETA_DEMO["normalized"],
            settings=sampler_for(settings),
            rng=rng,
        )
        rows = [make_row(spec, 0, alignment=alignment(weights, samples))]
    evaluation_seed = learner_seed.spawn(2)[1]
    rows[-1].update(test_rewards(spec.domain, samples.mean_direction(), weights, evaluation_seed))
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
            0 if label == IRL else n_queries,
            tuple(sorted(options.items())),
        )
        for domain in settings.domains or DOMAINS
        for label, options in variants().items()
        for r in range(runs_of(sys.modules[__name__], settings))
    ]


def finals(table: Table, domain: str, variant: str, column: str) -> np.ndarray:
    """Each run's last recorded value of ``column``."""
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

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    names = ["DemPref (VR)", "Bayesian IRL", "DemPref (IG weak)"]
    for ax, column, title in zip(
        axes,
        ("alignment", "test_reward"),
        ("final alignment", "true reward in the test variant"),
        strict=True,
    ):
        for domain in table.domains:
            values = [finals(table, domain, v, column) for v in ARMS]
            means = [np.nanmean(v) if v.size else 0 for v in values]
            errs = [np.nanstd(v, ddof=1) / np.sqrt(len(v)) if len(v) > 1 else 0 for v in values]
            bars = ax.bar(names, means, yerr=errs, capsize=4)
            ax.bar_label(bars, fmt="%.2f", fontsize=8)
            for i, v in enumerate(values):
                ax.scatter(np.full(len(v), i) + 0.25, v, s=6, color="black", zorder=3)
        ax.set_title(title)
        ax.tick_params(axis="x", labelsize=8)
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
        f"The robot executes the best, under its learned reward, of {N_TEST_RESTARTS} "
        "independent trajectory optimizations in the test variant"
        + (f" ({TEST_EVALUATIONS:,} rollouts each)" if TEST_EVALUATIONS else "")
        + ". The true optimum is the best of the same optimizations under the true "
        "weights. *Optimizer missed*: runs "
        "whose learned reward rates the true optimum above what the optimizations found.",
        "",
        "| domain | variant | alignment | true reward in test variant | best of the restarts "
        "| true optimum | optimizer missed |",
        "|---|---|---|---|---|---|---|",
    ]
    for domain in table.domains:
        for variant in ARMS:
            a = finals(table, domain, variant, "alignment")
            if not a.size:
                continue
            r = finals(table, domain, variant, "test_reward")
            best = finals(table, domain, variant, "test_reward_best_restart")
            optimum = finals(table, domain, variant, "test_optimum")
            missed = finals(table, domain, variant, "optimizer_missed")
            lines.append(
                f"| {domain} | {variant} | {np.nanmean(a):.3f} | {np.nanmean(r):.3f} "
                f"(min {np.nanmin(r):.2f}) | {np.nanmean(best):.3f} | {np.nanmean(optimum):.3f} "
                f"| {int(np.nansum(missed))} of {len(missed)} |"
            )
    return "\n".join(lines)


def findings(table: Table) -> list[Finding]:
    """H3 on the test-variant reward (the paper's task success); alignment is a separate,
    labelled row of ours; H4 (which system people prefer to train with) is not tested."""
    out: list[Finding] = []
    for arm in (DEMPREF, FULL):
        for hypothesis, column, claim in (
            ("H3", "test_reward", "DemPref's robot is more successful in the test variant "
             "than IRL's"),
            ("H3 (ours: alignment)", "alignment", "DemPref learns a reward closer to the "
             "user's than Bayesian IRL (not the paper's measure)"),
        ):  # fmt: skip
            pairs = {
                domain: (finals(table, domain, arm, column), finals(table, domain, IRL, column))
                for domain in table.domains
            }
            out += findings_from_pairs(
                hypothesis, f"{claim} ({arm})", pairs, what=f"{column}, {arm} vs {IRL}"
            )
    out += [
        Finding(
            "H4",
            "participants prefer to train the robot with DemPref rather than with IRL",
            domain,
            NOT_TESTED,
            "a preference of people: simulated users have none (run it with the study mode)",
        )
        for domain in table.domains
    ]
    return out
