"""The app's default cost of a question, tuned on simulated sessions that follow its flow.

A simulated session is what a person does in the app with its defaults: a learner made
from the app's default configuration (weak queries chosen by information gain, the app's
demonstration term, ``beta = 1``), on the app's query set of the robot (100,000 queries
for Driver and LDS, 2,000 for the simulator robots), one demonstration, then up to the
app's question limit of weak questions. The person has random true weights and answers
with ``beta = 1``. Their demonstration: on the robots a person drives (Driver, Lunar
Lander, Fetch), a trajectory optimized under their weights; on the others (LDS, Tosser),
the app's gallery of six random tries of the set, of which they pick one by their own
choice model (a six-option choice with ``beta = 1``).

Every session runs to the limit with no cost and records the best information gain
before each question; since a constant cost does not change which question is best,
the stopping rule with any cost ``epsilon`` is evaluated afterwards: it stops before the
first question whose gain is below ``epsilon``.

The tuning rule (:func:`tuned_cost`): on the tuning users, ``epsilon`` is the largest
cost such that, at it and at every smaller cost, the median session reaches at least
:data:`TARGET` (0.9) of the alignment it reaches at the question limit (rounded down to
four decimals). The test users (other people) report what that cost does: the
distribution of questions asked and the median of the same ratio; and what the costs
the app had before do on the same sessions.

The app's default (:func:`adopted_cost`): the tuned cost where it holds on the test users
(their median share at least :data:`TARGET`), else the cost the app had before. This
acceptance step was added after the first sweep's test users had been seen (the tuned
cost of Fetch and Tosser missed the target on them), so for the robots where it kept the
previous cost the test users are no longer a clean hold-out.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from dempref.core.choice import Strict
from dempref.domains import domain_class
from dempref.experiments.base import runs_of
from dempref.experiments.common import make_row, run_seeds
from dempref.experiments.results import Table
from dempref.experiments.spec import RunSpec, Settings
from dempref.experiments.stopping import stopping_query
from dempref.learner import make_learner
from dempref.runs import demonstrations, simulated_user
from dempref.users import SimulatedUser

NAME = "app-cost"
TITLE = "The app's default cost of a question: simulated sessions with a demonstration"
DOMAINS = ("lds", "driver", "lunar_lander", "tosser", "fetch")
DEFAULT_RUNS = 16
TUNING, TEST = "tuning users", "test users"
TARGET = 0.9
"""The share of the question limit's alignment a median session must reach."""
GALLERY = 6
"""Random tries a gallery shows (the app's default)."""
OWN_QUERY_SETS = DOMAINS  # each robot's set has the app's size, not the sweep's
DEFAULT_QUERIES = 20
"""The app's question limit (a test holds it to the app's default)."""

PREVIOUS_COSTS = {
    "linear": {
        "lds": 0.2636,
        "driver": 0.1832,
        "tosser": 0.0941,
        "fetch": 0.1568,
        "lunar_lander": 0.2140,
    },
    "gp": {
        "lds": 0.2444,
        "driver": 0.2665,
        "tosser": 0.2990,
        "fetch": 0.1953,
        "lunar_lander": 0.2398,
    },
}
"""The app's default costs before this tuning (tuned without a demonstration by the
``stopping-constant`` experiment), evaluated on the same sessions for comparison."""


def _app() -> Any:
    from dempref.app import config  # the app's own defaults (needs the app extra)

    return config


def app_set_size(domain: str) -> int:
    """The size of the app's query set of ``domain`` (the server's defaults)."""
    offer = _app().Offer(domains=(domain,))
    return offer.n_queries if domain_class(domain).speed == "fast" else offer.sim_queries


def question_limit() -> int:
    """The app's default limit of questions per session."""
    return int(_app().default_config()["max_queries"])


def variants(protocol: str | None = None) -> dict[str, dict[str, Any]]:
    return {TUNING: {}, TEST: {}}


def plan(settings: Settings) -> list[RunSpec]:
    """Tuning users are runs 0..R-1, test users R..2R-1: different people."""
    import sys

    runs = runs_of(sys.modules[__name__], settings)
    n_queries = settings.queries or question_limit()
    return [
        RunSpec(NAME, domain, label, offset + r, n_queries)
        for domain in settings.domains or DOMAINS
        for label, offset in ((TUNING, 0), (TEST, runs))
        for r in range(runs)
    ]


def session_spec(domain: str, reward: str) -> Any:
    """The learner of an app session on ``domain`` with ``reward``, with no cost."""
    config = _app()
    fields = config.default_config() | {"domain": domain, "reward": reward, "cost": 0.0}
    return config.learner_spec(fields)


def _query_set(domain: str, settings: Settings) -> Any:
    from dempref.queries.generation import cached_query_set

    return cached_query_set(
        domain, app_set_size(domain), seed=0, jobs=settings.jobs, cache_dir=settings.cache_dir
    )


def demonstration(
    person: SimulatedUser,
    domain: str,
    query_set: Any,
    seed: np.random.SeedSequence,
    settings: Settings,
) -> np.ndarray:
    """The person's demonstration ``(1, d)`` in the app's flow: driven (optimized under their
    weights) where the app lets them drive, else picked from a gallery of random tries."""
    if domain_class(domain).teleoperation is not None:
        return demonstrations(
            person,
            1,
            source="optimize",
            query_set=query_set,
            seed=seed,
            domain=domain,
            cache_dir=settings.cache_dir,
        )
    rng = np.random.default_rng(seed)
    trajectories = query_set.trajectory_features
    shown = rng.choice(len(trajectories), size=min(GALLERY, len(trajectories)), replace=False)
    picker = SimulatedUser(person.weights, Strict(beta=person.choice.beta), rng=rng)
    return trajectories[shown[picker(trajectories[shown])]][None]


def run(spec: RunSpec, settings: Settings) -> list[dict[str, Any]]:
    """One simulated session to the question limit, recording each question's best gain."""
    learning = session_spec(spec.domain, settings.reward)
    query_set = _query_set(spec.domain, settings)
    seeds = run_seeds(spec, settings)
    person = simulated_user(learning, query_set.d, seeds)
    demo = demonstration(person, spec.domain, query_set, seeds.demonstrations, settings)
    learner = make_learner(learning, query_set, np.random.default_rng(seeds.learner))
    learner.add_demonstrations(demo)  # as the app: the session exists, then the demonstration

    def aligned() -> float:
        return learner.alignment(person.weights)

    rows = [make_row(spec, 0, alignment=aligned(), reward=settings.reward)]
    start = time.perf_counter()
    for record in learner.iterate(person, max_queries=spec.n_queries, stopping=False):
        rows.append(
            make_row(
                spec,
                record.number,
                query_index=int(record.index),
                alignment=aligned(),
                answer=record.answer,
                about_equal=int(record.answer == person.choice.about_equal),
                objective=record.objective,
                cost=record.cost,
                seconds=time.perf_counter() - start,
                reward=settings.reward,
            )
        )
        start = time.perf_counter()
    return rows


# ----- analysis ------------------------------------------------------------------------------
def session_outcomes(
    alignment_curves: np.ndarray, objectives: np.ndarray, epsilon: float
) -> tuple[np.ndarray, np.ndarray]:
    """Questions asked ``(n,)`` and the share of the limit's alignment reached ``(n,)`` of each
    session under cost ``epsilon``.

    Args:
        alignment_curves: ``(n, limit + 1)`` alignment before any question, then after each.
        objectives: ``(n, limit + 1)``; entry ``i`` the best gain when choosing question ``i``
            (entry 0 unused).
        epsilon: the cost of a question.
    """
    stops = np.array([stopping_query(o, epsilon) for o in objectives])
    reached = alignment_curves[np.arange(len(stops)), stops]
    limit = alignment_curves[:, -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        share = np.where(limit > 0, reached / limit, np.where(reached >= limit, 1.0, 0.0))
    return stops, share


def tuned_cost(alignment_curves: np.ndarray, objectives: np.ndarray) -> float:
    """The largest cost at which, and at every smaller cost, the median session reaches at
    least :data:`TARGET` of the limit's alignment; rounded down to four decimals.

    The outcome changes only where the cost passes one of the recorded gains, so these
    (and 0) are the costs to check, in increasing order.
    """
    gains = objectives[:, 1:]
    candidates = np.unique(np.r_[0.0, gains[np.isfinite(gains)]])
    best = 0.0
    for lower, upper in zip(candidates, np.r_[candidates[1:], np.inf], strict=True):
        # Every cost in (lower, upper] behaves as `upper`; just above `lower` is the first.
        probe = math.nextafter(lower, math.inf) if np.isfinite(upper) else lower + 1.0
        _, share = session_outcomes(alignment_curves, objectives, probe)
        if np.median(share) < TARGET:
            break
        best = float(upper) if np.isfinite(upper) else float(lower)
    return math.floor(best * 1e4) / 1e4


def analyse(table: Table, reward: str) -> dict[str, dict[str, Any]]:
    """Per domain: the tuned cost, and on the test users what it and the previous cost do."""
    out = {}
    for domain in table.domains:
        tune_m = table.curves(domain, TUNING)
        tune_o = table.curves(domain, TUNING, "objective")
        test_m = table.curves(domain, TEST)
        test_o = table.curves(domain, TEST, "objective")
        if not tune_m.size or not test_m.size:
            continue
        epsilon = tuned_cost(tune_m, tune_o)
        _, tune_share = session_outcomes(tune_m, tune_o, epsilon)
        stops, share = session_outcomes(test_m, test_o, epsilon)
        previous = PREVIOUS_COSTS[reward].get(domain, float("nan"))
        old_stops, old_share = session_outcomes(test_m, test_o, previous)
        out[domain] = {
            "epsilon": epsilon,
            "tuning_median_share": float(np.median(tune_share)),
            "stops": stops,
            "median_share": float(np.median(share)),
            "alignment_at_stop": test_m[np.arange(len(stops)), stops],
            "alignment_at_limit": test_m[:, -1],
            "alignment_before": test_m[:, 0],
            "previous": previous,
            "previous_stops": old_stops,
            "previous_median_share": float(np.median(old_share)),
        }
    return out


def adopted_cost(outcome: dict[str, Any]) -> float:
    """The app's default cost from one domain's :func:`analyse` outcome: the tuned cost when
    the test users' median share reaches :data:`TARGET`, else the previous cost."""
    if outcome["median_share"] >= TARGET or not math.isfinite(outcome["previous"]):
        return float(outcome["epsilon"])
    return float(outcome["previous"])


def _quartiles(values: np.ndarray) -> str:
    q = np.percentile(values, [0, 25, 50, 75, 100])
    return " / ".join(f"{v:g}" for v in q)


def tables(table: Table) -> str:
    reward = _reward_of(table)
    limit = max(table.curves(d, TEST).shape[1] for d in table.domains) - 1
    lines = [
        "## The tuned cost and what it does",
        "",
        f"Reward: {reward}. Question limit: {limit}. Share: alignment when the rule stops "
        "divided by the alignment at the limit, per session; the rule's target is a median "
        f"share of at least {TARGET}. Questions asked: min / 25 % / median / 75 % / max over "
        "the test users.",
        "",
        "| domain | tuned epsilon | tuning median share | test median share | questions "
        "asked (test) | alignment before / at stop / at limit (test means) | previous "
        "epsilon | its questions asked (test) | its median share | app default |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for domain, r in analyse(table, reward).items():
        lines.append(
            f"| {domain} | {r['epsilon']:.4f} | {r['tuning_median_share']:.3f} | "
            f"{r['median_share']:.3f} | {_quartiles(r['stops'])} | "
            f"{np.mean(r['alignment_before']):.3f} / {np.mean(r['alignment_at_stop']):.3f} / "
            f"{np.mean(r['alignment_at_limit']):.3f} | {r['previous']:.4f} | "
            f"{_quartiles(r['previous_stops'])} | {r['previous_median_share']:.3f} | "
            f"{adopted_cost(r):.4f} |"
        )
    lines += [
        "",
        "App default: the tuned epsilon where the test users' median share reaches "
        f"{TARGET}, else the previous epsilon (a step added after this sweep's test users "
        "were first seen; where it kept the previous cost, they are no longer a clean "
        "hold-out).",
    ]
    return "\n".join(lines)


def _reward_of(table: Table) -> str:
    rewards = {r.get("reward", "linear") for r in table.rows}
    return rewards.pop() if len(rewards) == 1 else "linear"
