"""H9: optimal stopping with a query-dependent (interpretability) cost (paper sec. 7.5).

Scales: information gain is in bits (at most ``log2 3`` for a weak query); the
interpretability term ``max_{j != i*} |Psi_j| - |Psi_{i*}|`` is divided by the
median largest single-feature gap of the domain's query set, so a query whose
one feature differs by a typical gap (and the others not at all) earns one
bit. No query is asked twice.

Because the cost is ``epsilon`` plus a part that does not depend on epsilon,
the best query does not depend on epsilon either: every user is taught with
epsilon = 0 for the whole budget, recording the best objective at each query,
and epsilon is applied afterwards. Epsilon is tuned on one group of simulated
users as the paper does — for each user, the epsilon that makes the objective
zero at the first query ``i`` whose alignments ``m_i, m_{i-1}, m_{i-2}`` lie in
one band of width 0.02, averaged — and tested on another group: each test
user stops at the first query whose objective minus epsilon is negative.

The claim that can fail: on the test users, the stopping rule's cumulative
reward ``sum (objective - epsilon)`` beats that of the best fixed number of
queries, chosen on the tuning users (the rule a designer would use without
optimal stopping).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from dempref.experiments.base import runs_of
from dempref.experiments.plots import stopping_figure
from dempref.experiments.protocols import (
    OURS,
    PAPER,
    Protocol,
    Scale,
    Source,
)
from dempref.experiments.results import Finding, Table, findings_from_pairs
from dempref.experiments.spec import RunSpec, Settings
from dempref.experiments.verdicts import ALPHA, CONTRADICTED, holm, verdict

NAME = "stopping"
TITLE = "Optimal stopping, query-dependent cost (H9)"
DOMAINS = ("lds", "driver", "tosser", "fetch")
DEFAULT_QUERIES = 30
COST_KIND = "interpretability"
BAND = 0.02
TUNING, TEST = "tuning users", "test users"


def variants(protocol: str | None = None) -> dict[str, dict[str, Any]]:
    return {TUNING: _options(COST_KIND, protocol), TEST: _options(COST_KIND, protocol)}


DEFAULT_RUNS = 16

_STOPPING_SCALE = Scale.fitted(
    runs=16, queries=30, paper_runs=100, report_queries=(0, 5, 10, 20, 30)
)
_TUNING = Source(
    "ε",
    "the paper's rule on the tuning users: the objective at the first "
    "query whose last three alignments lie in one band of 0.02, averaged; tested "
    "on as many other users",
    f"{PAPER} (no code in either repository)",
)
PROTOCOLS = {
    "authors": Protocol(
        "authors",
        "optimal stopping with the interpretability cost as the authors' code ran it.",
        unavailable="neither of the authors' repositories contains the interpretability cost "
        "or the tuning of ε.",
    ),
    "paper": Protocol(
        "paper",
        "the interpretability cost exactly as the paper writes it, in feature units.",
        settings={"beta": 1.0},
        options={"weights": "sphere", "cost_scale": 1.0},
        scale=_STOPPING_SCALE,
        table=(
            Source("simulated user", "weak answers, β = 1, δ = 1", f"{PAPER}: its choice models"),
            Source("true weights", "uniform on the unit sphere", PAPER),
            Source(
                "cost", "c(Q) = ε − |Ψ_i*| + max_j≠i* |Ψ_j|, Ψ in feature units (scale 1)", PAPER
            ),
            _TUNING,
            Source(
                "queries",
                "weak, by information gain minus the cost",
                OURS + " (the "
                "paper's section does not name the query type; its order experiment is weak)",
            ),
        ),
        quirks=(
            "With features of order one the feature-gap part of the cost is of the same size "
            "as the information gain (bits, at most log2 3), so the cost decides the queries.",
        ),
    ),
    "ours": Protocol(
        "ours",
        "the interpretability cost with its feature gaps scaled to the information gain's range.",
        settings={"beta": 1.0},
        options={"weights": "sphere", "cost_scale": "typical"},
        scale=_STOPPING_SCALE,
        table=(
            Source("simulated user", "weak answers, β = 1, δ = 1", f"{PAPER}: its choice models"),
            Source("true weights", "uniform on the unit sphere", PAPER),
            Source(
                "cost scale",
                "the feature gaps divided by the median largest gap of the "
                "domain's query set, so that one typical gap costs one bit",
                OURS,
            ),
            _TUNING,
        ),
    ),
}
"""The protocols of this experiment."""


def _options(cost_kind: str, protocol: str | None = None) -> dict[str, Any]:
    options = {"acquisition": "information", "query": "weak", "cost": 0.0, "cost_kind": cost_kind}
    if cost_kind == "interpretability" and protocol is None:
        options["cost_scale"] = "typical"
    return options


def plan_for(name: str, cost_kind: str, settings: Settings, module: Any) -> list[RunSpec]:
    """Tuning users are runs 0..R-1, test users R..2R-1: different people."""
    runs = runs_of(module, settings)
    n_queries = settings.queries or DEFAULT_QUERIES
    shared = {}
    if settings.protocol is not None:
        shared = dict(module.PROTOCOLS[settings.protocol].options)
    options = tuple(sorted((shared | _options(cost_kind, settings.protocol)).items()))
    return [
        RunSpec(name, domain, label, offset + r, n_queries, options)
        for domain in settings.domains or DOMAINS
        for label, offset in ((TUNING, 0), (TEST, runs))
        for r in range(runs)
    ]


def plan(settings: Settings) -> list[RunSpec]:
    return plan_for(NAME, COST_KIND, settings, sys.modules[__name__])


def tuned_epsilon(alignment: np.ndarray, objective: np.ndarray, band: float = BAND) -> float:
    """The paper's epsilon for one user: the objective at the first query ``i`` (>= 3) whose
    alignments ``m_i, m_{i-1}, m_{i-2}`` lie within ``band``; NaN if there is none.

    Args:
        alignment: ``(n_queries + 1,)``, entry 0 before any query.
        objective: ``(n_queries + 1,)``, entry ``i`` the best objective when choosing query ``i``.
    """
    for i in range(3, len(alignment)):
        window = alignment[i - 2 : i + 1]
        if window.max() - window.min() <= band:
            return float(objective[i])
    return float("nan")


def stopping_query(objective: np.ndarray, epsilon: float) -> int:
    """Queries asked before the rule stops: the first ``i`` with ``objective_i - eps < 0``
    stops before query ``i`` is asked."""
    below = np.flatnonzero(objective[1:] - epsilon < 0)
    return int(below[0]) if below.size else len(objective) - 1


def cumulative_rewards(objective: np.ndarray, epsilon: float) -> np.ndarray:
    """``(n_users, n_queries)`` cumulative reward after each query, from the objectives
    ``(n_users, n_queries)`` of queries 1.. (NaN where a run has no row: counted as 0)."""
    return np.cumsum(np.nan_to_num(objective - epsilon), axis=1)


def at_count(rewards: np.ndarray, count: int) -> np.ndarray:
    """Each user's cumulative reward after ``count`` queries (0 before any)."""
    return rewards[:, count - 1] if count > 0 else np.zeros(len(rewards))


def best_fixed_count(rewards: np.ndarray) -> int:
    """The number of queries (0..) with the highest mean cumulative reward over users."""
    means = np.r_[0.0, rewards.mean(axis=0)] if rewards.size else np.zeros(1)
    return int(np.argmax(means))


def analyse(table: Table) -> dict[str, dict[str, Any]]:
    """Per domain: the tuned epsilon, the test users' stopping queries, reward curves and
    the rewards and alignments of the rule, of the best fixed count and of each user's best."""
    out = {}
    for domain in table.domains:
        tune_m, tune_o = table.curves(domain, TUNING), table.curves(domain, TUNING, "objective")
        eps = np.array([tuned_epsilon(m, o) for m, o in zip(tune_m, tune_o, strict=True)])
        epsilon = float(np.nanmean(eps)) if np.isfinite(eps).any() else float("nan")
        fixed = best_fixed_count(cumulative_rewards(tune_o[:, 1:], epsilon))
        test_o = table.curves(domain, TEST, "objective")[:, 1:]
        test_m = table.curves(domain, TEST)
        rewards = cumulative_rewards(test_o, epsilon)
        stops = np.array([stopping_query(np.r_[np.nan, o], epsilon) for o in test_o])
        at_stop = np.array([at_count(r[None], s)[0] for r, s in zip(rewards, stops, strict=True)])
        users = np.arange(len(stops))
        out[domain] = {
            "epsilon": epsilon,
            "n_tuned": int(np.isfinite(eps).sum()),
            "stops": stops,
            "n_never_stopped": int(np.sum(stops == test_o.shape[1])),
            "rewards": rewards,
            "at_stop": at_stop,
            "best": np.maximum(rewards.max(axis=1), 0.0) if rewards.size else rewards,
            "fixed_count": fixed,
            "at_fixed": at_count(rewards, fixed),
            "alignment_at_stop": test_m[users, stops] if test_m.size else np.zeros(0),
            "alignment_at_fixed": test_m[:, fixed] if test_m.size else np.zeros(0),
            "alignment_at_limit": test_m[:, -1] if test_m.size else np.zeros(0),
            "ratio": best_ratios(at_stop, np.maximum(rewards.max(axis=1), 0.0))
            if rewards.size
            else np.zeros(0),
            "value_range": _range(table, domain, "objective", "cost"),
            "cost_range": _range(table, domain, "cost"),
        }
    return out


def _range(table: Table, domain: str, *columns: str) -> tuple[float, float]:
    """5th and 95th percentile of ``columns[0] + columns[1]`` (the value from objective and
    cost) or of ``columns[0]`` over every query of every user."""
    values = table.curves(domain, TEST, columns[0])[:, 1:]
    if len(columns) > 1:
        values = values + table.curves(domain, TEST, columns[1])[:, 1:]
    values = values[np.isfinite(values)]
    if not values.size:
        return (float("nan"), float("nan"))
    return (float(np.percentile(values, 5)), float(np.percentile(values, 95)))


def figures(table: Table, out: Path) -> list[Path]:
    results = analyse(table)
    curves = {d: {"test users": r["rewards"]} for d, r in results.items()}
    stops = {d: r["stops"] for d, r in results.items()}
    return [stopping_figure(curves, stops, out / f"{NAME}.png", title=TITLE)]


def tables(table: Table) -> str:
    lines = [
        "## Optimal stopping",
        "",
        "Value (information gain, bits) and cost: 5th–95th percentile over the test users' "
        "chosen queries. Fixed count: the number of queries with the best mean cumulative "
        "reward on the tuning users.",
        "",
        "| domain | value | cost (epsilon 0) | tuned epsilon (users) | mean stopping query "
        "(never stopped) | reward at stop | fixed count | reward at fixed count | each user's "
        "best | rule / best (mean) | alignment at stop | alignment at fixed count | "
        "alignment at the limit |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    results = analyse(table)
    for domain, r in results.items():
        lines.append(
            f"| {domain} | {r['value_range'][0]:.2f} – {r['value_range'][1]:.2f} | "
            f"{r['cost_range'][0]:.2f} – {r['cost_range'][1]:.2f} | "
            f"{r['epsilon']:.4f} ({r['n_tuned']}) | "
            f"{r['stops'].mean():.1f} ({r['n_never_stopped']}) | {r['at_stop'].mean():.3f} | "
            f"{r['fixed_count']} | {r['at_fixed'].mean():.3f} | {r['best'].mean():.3f} | "
            f"{np.mean(r['ratio']):.3f} | "
            f"{np.mean(r['alignment_at_stop']):.3f} | {np.mean(r['alignment_at_fixed']):.3f} | "
            f"{np.mean(r['alignment_at_limit']):.3f} |"
        )
    poor = [
        f"{d} ({np.mean(r['alignment_at_stop']):.2f} at the stop against "
        f"{np.mean(r['alignment_at_limit']):.2f} at the limit)"
        for d, r in results.items()
        if len(r["alignment_at_stop"])
        and np.mean(r["alignment_at_limit"]) - np.mean(r["alignment_at_stop"]) > 0.1
    ]
    if poor:
        lines += [
            "",
            "Where the rule stops while the reward is still far from learned — the cost "
            "ends the questions, not the information — it is a poor deal for a user who "
            "wants the reward learned: " + "; ".join(poor) + ".",
        ]
    return "\n".join(lines)


NEAR_BEST = 0.95
"""H9 as the paper states it: the rule ends near each user's best cumulative reward, i.e.
the mean ratio of the rule's reward to the user's best is at least this."""


def best_ratios(at_stop: np.ndarray, best: np.ndarray) -> np.ndarray:
    """Each test user's cumulative reward at the rule's stop divided by the user's best
    over every stopping point (0 queries included, so the best is >= 0 and >= the rule's).

    A user whose best is 0 (no query was ever worth its cost) gets 1 if the rule asked
    nothing and 0 otherwise: the rule cost them reward they could have kept.
    """
    at_stop, best = np.asarray(at_stop, float), np.asarray(best, float)
    ratios = np.where(best > 0, at_stop / np.where(best > 0, best, 1.0), 0.0)
    return np.where((best <= 0) & (at_stop >= 0), 1.0, ratios)


def near_best_findings(results: dict[str, dict[str, Any]], alpha: float = ALPHA) -> list[Finding]:
    """H9 per domain: the mean ratio of :func:`best_ratios` is at least :data:`NEAR_BEST`.

    One-sided one-sample t-tests of ``mean > NEAR_BEST`` and ``mean < NEAR_BEST``, Holm
    across the domains: *supported* when the first is significant (the one-sided 95 % lower
    bound of the mean clears 0.95), *contradicted* when the second is, otherwise *not
    significant* or *opposite, not significant* by the side of the mean.
    """
    ratios = {d: best_ratios(r["at_stop"], r["best"]) for d, r in results.items()}
    ratios = {d: v[np.isfinite(v)] for d, v in ratios.items() if len(v)}
    tests = {d: _one_sample(v, NEAR_BEST) for d, v in ratios.items()}
    greater = holm([t[0] for t in tests.values()])
    less = holm([t[1] for t in tests.values()])
    out = []
    for (domain, (_, _, lower, upper)), hg, hl in zip(tests.items(), greater, less, strict=True):
        values = ratios[domain]
        mean = float(values.mean())
        verdict_ = verdict(hg, hl, mean - NEAR_BEST, alpha)
        shown = f"Holm p = {hg:.2g}"
        if verdict_ == CONTRADICTED:
            shown = f"Holm p of the opposite direction = {hl:.2g} (of the claim: {hg:.2g})"
        out.append(
            Finding(
                "H9",
                f"the stopping rule ends within {1 - NEAR_BEST:.0%} of each user's best "
                "cumulative reward (mean ratio >= 0.95)",
                domain,
                verdict_,
                f"ratio of the rule's cumulative reward to the user's best: mean {mean:.3f}, "
                f"one-sided 95 % bounds [{lower:.3f}, {upper:.3f}], n = {len(values)}; " + shown,
                None,
                float(hg),
                float(hl),
            )
        )
    return out


def _one_sample(values: np.ndarray, target: float) -> tuple[float, float, float, float]:
    """One-sided p of mean > target and of mean < target, and one-sided 95 % bounds."""
    n = len(values)
    mean = float(values.mean())
    sd = float(values.std(ddof=1)) if n > 1 else 0.0
    if n < 2 or sd == 0.0:
        exact = n >= 2
        p_greater = 0.0 if exact and mean > target else 1.0
        p_less = 0.0 if exact and mean < target else 1.0
        return p_greater, p_less, mean, mean
    t = (mean - target) / (sd / np.sqrt(n))
    half = float(stats.t.ppf(0.95, n - 1)) * sd / np.sqrt(n)
    return float(stats.t.sf(t, n - 1)), float(stats.t.cdf(t, n - 1)), mean - half, mean + half


def findings(table: Table) -> list[Finding]:
    results = analyse(table)
    out = near_best_findings(results)
    out += findings_from_pairs(
        "H9 (fixed count)",
        "the stopping rule gets more cumulative reward than the best fixed number of queries "
        "(chosen on the tuning users)",
        {d: (r["at_stop"], r["at_fixed"]) for d, r in results.items() if len(r["at_stop"])},
        what="cumulative reward of the test users, stopping rule vs fixed count",
    )
    return out
