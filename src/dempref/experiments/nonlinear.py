"""N1-N4: a GP reward learned by DemPref, against linear DemPref, on nonlinear truths.

Simulated users whose true reward is not linear in the features
(:mod:`dempref.experiments.truths`: a quadratic bowl on LDS; a preferred speed band and a
sharp penalty near the other car on Driver; a random GP draw on a synthetic trajectory
set) and, as a control, linear users on every domain. Each user gives one
demonstration (the best trajectory of the query set under its true reward) and
answers weak queries (beta of the sweep, delta 1). Every learner weighs the
demonstration by the normalized likelihood (whatever ``--demo-likelihood`` says: a GP
reward has no other) with the sweep's ``beta_D``. Learners:

- ``GP, IG, 1 demo``: DemPref with a GP reward (the sweep's learner with
  ``reward="gp"`` and the specification's GP defaults: RBF kernel, 200 random features,
  median lengthscale), information gain;
- ``GP, IG, 0 demos``, ``GP, random, 1 demo``, ``GP, VR, 1 demo``: the same without
  the demonstration, or with random / volume-removal queries;
- ``linear, IG, 1 demo``: linear DemPref (unit ball, information gain);
- ``GP + linear part, IG, 1 demo``: the GP learner whose prior adds a linear reward of
  scale 1 (``gp_linear=1``) to the stationary kernel.

Measures, on 1,000 held-out trajectories of the domain (not in the query set), of the
posterior-mean learned reward: ``tau``, Kendall's tau with the true reward;
``regret``, the normalized regret of the held-out trajectory it rates best (0 best, 1
a random pick); for the linear control also ``alignment`` (of each GP sample's
least-squares linear fit, :func:`dempref.core.metrics.fitted_alignment`).

Claims, each a paired comparison per (domain, truth) judged by
:mod:`dempref.experiments.verdicts`:

- N1: on nonlinear truths the GP learner beats linear DemPref after 20 queries (tau,
  and regret);
- N2: a demonstration speeds up the GP learner (mean tau over queries, as H1);
- N3: information gain beats random queries and volume removal for the GP learner
  (mean tau over queries);
- N4: on the linear control the GP learner is within :data:`MARGIN` of linear DemPref
  after 20 queries (tau, and alignment): "GP + margin beats linear".

N1 and N4 are also judged for the GP learner with a linear part.
"""

from __future__ import annotations

import functools
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from dempref.core.metrics import alignment, fitted_alignment, kendall_tau, normalized_regret
from dempref.experiments.base import runs_of
from dempref.experiments.common import learner_spec, make_row, query_set_for, run_seeds
from dempref.experiments.plots import _panels, _save
from dempref.experiments.results import Finding, Table, findings_from_pairs, mean_se
from dempref.experiments.spec import RunSpec, Settings
from dempref.experiments.truths import DOMAIN_TRUTHS, LINEAR_TRUTH, make_truth
from dempref.learner import make_learner
from dempref.learner_spec import LearnerSpec
from dempref.queries.sets import QuerySet
from dempref.users import RewardUser

NAME = "nonlinear"
REWARDS = ("linear",)
"""The sweep's reward models (``--reward``) this experiment takes; ``REWARD_NOTE`` says why."""
REWARD_NOTE = "it compares the linear and the GP reward itself, variant by variant"
TITLE = "Nonlinear rewards: DemPref with a GP reward (N1-N4)"
DOMAINS = ("lds", "driver", "synthetic")
DEFAULT_QUERIES = 20
DEFAULT_RUNS = 16
OWN_QUERY_SETS = ("synthetic",)
"""Domains whose query sets this module makes itself (the runner does not generate them)."""

GP, GP_NO_DEMO, GP_RANDOM, GP_VR, LINEAR, GP_LINEAR = (
    "GP, IG, 1 demo",
    "GP, IG, 0 demos",
    "GP, random, 1 demo",
    "GP, VR, 1 demo",
    "linear, IG, 1 demo",
    "GP + linear part, IG, 1 demo",
)
LEARNERS = {
    GP: {"reward": "gp", "acquisition": "information", "n_demos": 1},
    GP_NO_DEMO: {"reward": "gp", "acquisition": "information", "n_demos": 0},
    GP_RANDOM: {"reward": "gp", "acquisition": "random", "n_demos": 1},
    GP_VR: {"reward": "gp", "acquisition": "volume", "n_demos": 1},
    LINEAR: {"reward": "linear", "acquisition": "information", "n_demos": 1},
    GP_LINEAR: {"reward": "gp", "acquisition": "information", "n_demos": 1, "gp_linear": 1.0},
}
"""Each learner as changes of the sweep's :class:`~dempref.learner_spec.LearnerSpec`
(``reward``, ``acquisition``), and the user's demonstrations."""
MARGIN = 0.05
"""N4's margin: the GP learner may trail linear DemPref by this much on the linear control."""
CLAIM_QUERY = 20
"""The query count of N1 and N4 (the last query when a sweep asks fewer)."""
N_HELD_OUT = 1_000
SYNTHETIC_D = 4
SYNTHETIC_TRAJECTORIES = 2_000
REFERENCE_SIZE = 2_000
"""Trajectories of the query set that scale a truth (and standardize the GP's features)."""


def label(truth: str, learner: str) -> str:
    """The variant label of ``learner`` teaching users of ``truth``."""
    return f"{truth}: {learner}"


def variants(protocol: str | None = None) -> dict[str, dict[str, Any]]:
    """Every (truth, learner) of every domain; :func:`plan` keeps each domain's truths."""
    truths = dict.fromkeys(t for ts in DOMAIN_TRUTHS.values() for t in ts)
    return {
        label(truth, name): {"truth": truth, **options}
        for truth in truths
        for name, options in LEARNERS.items()
    }


def plan(settings: Settings) -> list[RunSpec]:
    n_queries = settings.queries or DEFAULT_QUERIES
    runs = runs_of(sys.modules[__name__], settings)
    return [
        RunSpec(NAME, domain, name, r, n_queries, tuple(sorted(options.items())))
        for domain in settings.domains or DOMAINS
        for name, options in variants().items()
        if options["truth"] in DOMAIN_TRUTHS[domain]
        for r in range(runs)
    ]


# ----- the sets of a domain (cached per process) ----------------------------------------------
def query_set_of(domain: str, settings: Settings) -> QuerySet:
    """The domain's query set: the sweep's generated set, or pairs of the synthetic set."""
    if domain == "synthetic":
        return _synthetic_set(settings.seed, settings.query_set_size)
    return query_set_for(domain, settings)


@functools.lru_cache(maxsize=4)
def _synthetic_set(seed: int, n_queries: int) -> QuerySet:
    rng = np.random.default_rng([seed, 1])
    features = rng.standard_normal((SYNTHETIC_TRAJECTORIES, SYNTHETIC_D))
    names = tuple(f"x{i + 1}" for i in range(SYNTHETIC_D))
    return QuerySet.from_features(features, names=names, max_pairs=n_queries, rng=seed)


@functools.lru_cache(maxsize=4)
def held_out(domain: str, seed: int) -> np.ndarray:
    """``(N_HELD_OUT, d)`` features of fresh trajectories of the domain (seeded by the sweep)."""
    rng = np.random.default_rng([seed, 2])
    if domain == "synthetic":
        return rng.standard_normal((N_HELD_OUT, SYNTHETIC_D))
    from dempref.domains import make

    env = make(domain)
    try:
        return env.batch_features(env.sample_params(N_HELD_OUT, rng=rng))
    finally:
        env.close()


def learner_of(settings: Settings, options: dict[str, Any]) -> LearnerSpec:
    """The sweep's learner with a variant's reward and acquisition: weak queries with
    delta 1, demonstrations by the normalized likelihood (a GP reward has no other)."""
    return learner_spec(settings, query="weak", delta=1.0).replace(
        reward=options["reward"],
        acquisition=options["acquisition"],
        demo_likelihood="normalized",
        gp_linear=options.get("gp_linear", 0.0),
    )


# ----- one run --------------------------------------------------------------------------------
def run(spec: RunSpec, settings: Settings) -> list[dict[str, Any]]:
    options = spec.option_dict
    seeds = run_seeds(spec, settings)
    learning = learner_of(settings, options)
    source = query_set_of(spec.domain, settings)
    reference = source.reference_trajectories(REFERENCE_SIZE, rng=0)
    truth = make_truth(
        options["truth"], reference, np.random.default_rng(seeds.user), names=source.names or ()
    )
    user = RewardUser(truth, learning.choice_model(), rng=np.random.default_rng(seeds.answers))
    demonstrations = None
    if options["n_demos"]:
        trajectories = source.trajectory_features
        demonstrations = trajectories[user.best_trajectories(trajectories, options["n_demos"])]
    fitted = not learning.reward_class().linear_in_features  # samples are no weights on Phi
    learner = make_learner(
        learning, source, np.random.default_rng(seeds.learner), demonstrations=demonstrations
    )
    test = held_out(spec.domain, settings.seed)
    true_rewards = truth(test)

    def measures() -> dict[str, Any]:
        rewards = learner.reward_samples(test)  # (M, N)
        mean = rewards.mean(axis=0)
        out: dict[str, Any] = {
            "alignment": "",
            "tau": kendall_tau(mean, true_rewards),
            "regret": normalized_regret(mean, true_rewards),
        }
        if truth.weights is not None:
            out["alignment"] = (
                fitted_alignment(truth.weights, rewards, test)
                if fitted
                else alignment(truth.weights, learner.samples)
            )
        return out

    rows = [make_row(spec, 0, truth=options["truth"], **measures())]
    start = time.perf_counter()
    for record in learner.iterate(user, max_queries=spec.n_queries, stopping=False):
        features = source.query(record.index)
        rows.append(
            make_row(
                spec,
                record.number,
                truth=options["truth"],
                query_index=int(record.index),
                answer=record.answer,
                wrong=int(user.is_wrong(features, record.answer)),
                about_equal=int(record.answer == user.choice.about_equal),
                objective=record.objective,
                cost=record.cost,
                seconds=time.perf_counter() - start,
                **measures(),
            )
        )
        start = time.perf_counter()
    return rows


# ----- what the sweep shows -------------------------------------------------------------------
def _cases(table: Table) -> list[tuple[str, str]]:
    """(domain, truth) pairs present in the table, in order."""
    return [
        (domain, truth)
        for domain in table.domains
        for truth in DOMAIN_TRUTHS.get(domain, ())
        if table.curves(domain, label(truth, GP)).size
    ]


def _claim_query(table: Table) -> int:
    lengths = [table.curves(d, label(t, GP)).shape[1] - 1 for d, t in _cases(table)]
    return min([CLAIM_QUERY, *lengths]) if lengths else CLAIM_QUERY


def _at(table: Table, domain: str, variant: str, column: str, query: int) -> np.ndarray:
    curves = table.curves(domain, variant, column)
    return curves[:, query] if curves.size and curves.shape[1] > query else np.zeros(0)


def _mean_over_queries(table: Table, domain: str, variant: str, column: str) -> np.ndarray:
    curves = table.curves(domain, variant, column)
    return np.nanmean(curves[:, 1:], axis=1) if curves.size and curves.shape[1] > 1 else np.zeros(0)


def findings(table: Table) -> list[Finding]:
    query = _claim_query(table)
    cases = _cases(table)
    nonlinear = [(d, t) for d, t in cases if t != LINEAR_TRUTH]
    linear = [(d, t) for d, t in cases if t == LINEAR_TRUTH]

    def pairs(chosen: list, a: str, b: str, column: str, measure: Any) -> dict:
        return {
            f"{d} / {t}": (
                measure(table, d, label(t, a), column),
                measure(table, d, label(t, b), column),
            )
            for d, t in chosen
        }

    def at_query(table_: Table, d: str, v: str, column: str) -> np.ndarray:
        return _at(table_, d, v, column, query)

    out: list[Finding] = []
    for who, learner in _GP_LEARNERS:
        if not _present(table, learner):
            continue
        out += findings_from_pairs(
            "N1",
            f"on nonlinear truths the {who} ranks trajectories better than linear DemPref "
            f"after {query} queries",
            pairs(nonlinear, learner, LINEAR, "tau", at_query),
            what=f"Kendall tau at query {query}, {learner} vs {LINEAR}",
        )
        worse = pairs(nonlinear, learner, LINEAR, "regret", at_query)
        out += findings_from_pairs(
            "N1",
            f"on nonlinear truths the {who}'s best trajectory has lower regret than linear "
            f"DemPref's after {query} queries",
            {k: (b, a) for k, (a, b) in worse.items()},
            what=f"regret at query {query}, {LINEAR} vs {learner}",
        )
    out += findings_from_pairs(
        "N2",
        "a demonstration speeds up the GP learner",
        pairs(cases, GP, GP_NO_DEMO, "tau", _mean_over_queries),
        what=f"mean Kendall tau over queries, {GP} vs {GP_NO_DEMO}",
    )
    for other in (GP_RANDOM, GP_VR):
        out += findings_from_pairs(
            "N3",
            f"information gain beats {other.split(', ')[1]} queries for the GP learner",
            pairs(cases, GP, other, "tau", _mean_over_queries),
            what=f"mean Kendall tau over queries, {GP} vs {other}",
        )
    for who, learner in _GP_LEARNERS:
        if not _present(table, learner):
            continue
        for column in ("tau", "alignment"):
            gap = pairs(linear, learner, LINEAR, column, at_query)
            out += findings_from_pairs(
                "N4",
                f"on the linear control the {who} is within {MARGIN} ({column}) of linear "
                f"DemPref after {query} queries",
                {k: (a + MARGIN, b) for k, (a, b) in gap.items()},
                what=f"{column} at query {query}, {learner} + {MARGIN} vs {LINEAR}",
            )
    return out


_GP_LEARNERS = (("GP learner", GP), ("GP learner with a linear part", GP_LINEAR))
"""The learners N1 and N4 judge, with the words their claims use."""


def _present(table: Table, learner: str) -> bool:
    """Whether the table has runs of ``learner`` (a record may predate a learner)."""
    return any(table.curves(d, label(t, learner)).size for d, t in _cases(table))


def metric_figure(table: Table, path: Path, column: str, ylabel: str) -> Path:
    """Mean +- s.e. of ``column`` against query number; a panel per (domain, truth)."""
    from matplotlib import ticker

    cases = _cases(table) or [(d, "") for d in table.domains]
    plt, fig, axes = _panels(len(cases))
    for ax, (domain, truth) in zip(axes, cases, strict=True):
        for learner in LEARNERS:
            curves = table.curves(domain, label(truth, learner), column)
            if not curves.size or not np.isfinite(curves).any():
                continue
            mean, se = mean_se(curves)
            x = np.arange(len(mean))
            line = ax.plot(x, mean, linestyle="--" if learner == LINEAR else "-", label=learner)
            ax.fill_between(x, mean - se, mean + se, color=line[0].get_color(), alpha=0.2, lw=0)
        ax.set_title(f"{domain}: {truth}")
        ax.set_xlabel("query number")
        ax.xaxis.set_major_locator(ticker.MaxNLocator(integer=True))
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    return _save(fig, axes[0], f"{TITLE}: {ylabel}", path)


def figures(table: Table, out: Path) -> list[Path]:
    return [
        metric_figure(table, out / "nonlinear-tau.png", "tau", "Kendall tau (held-out)"),
        metric_figure(table, out / "nonlinear-regret.png", "regret", "normalized regret"),
    ]


def tables(table: Table) -> str:
    shown = sorted({0, 5, 10, _claim_query(table)})
    lines = [
        "## Kendall tau and normalized regret on held-out trajectories (mean ± s.e.)",
        "",
        "| domain | truth | learner | "
        + " | ".join(f"tau q{q}" for q in shown)
        + " | "
        + " | ".join(f"regret q{q}" for q in shown)
        + " |",
        "|---|---|---|" + "---|" * (2 * len(shown)),
    ]
    for domain, truth in _cases(table):
        for learner in LEARNERS:
            cells = []
            for column in ("tau", "regret"):
                curves = table.curves(domain, label(truth, learner), column)
                if not curves.size:
                    cells += [""] * len(shown)
                    continue
                mean, se = mean_se(curves)
                cells += [f"{mean[q]:.3f} ± {se[q]:.3f}" if q < len(mean) else "" for q in shown]
            lines.append(f"| {domain} | {truth} | {learner} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
