"""H9: optimal stopping with a query-dependent (interpretability) cost (paper sec. 7.5).

Because the cost is ``epsilon`` plus a part that does not depend on epsilon,
the best query does not depend on epsilon either: every user is taught with
epsilon = 0 for the whole budget, recording the best objective at each query,
and epsilon is applied afterwards. Epsilon is tuned on one group of simulated
users as the paper does — for each user, the epsilon that makes the objective
zero at the first query ``i`` whose alignments ``m_i, m_{i-1}, m_{i-2}`` lie in
one band of width 0.02, averaged — and tested on another group: each test
user stops at the first query whose objective minus epsilon is negative.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from dempref.experiments.base import runs_of
from dempref.experiments.plots import stopping_figure
from dempref.experiments.results import Finding, Table
from dempref.experiments.spec import RunSpec, Settings

NAME = "stopping"
TITLE = "Optimal stopping, query-dependent cost (H9)"
DOMAINS = ("lds", "driver", "tosser", "fetch")
DEFAULT_QUERIES = 30
COST_KIND = "interpretability"
BAND = 0.02
TUNING, TEST = "tuning users", "test users"


def variants() -> dict[str, dict[str, Any]]:
    return {TUNING: _options(COST_KIND), TEST: _options(COST_KIND)}


def _options(cost_kind: str) -> dict[str, Any]:
    return {"acquisition": "information", "query": "weak", "cost": 0.0, "cost_kind": cost_kind}


def plan_for(name: str, cost_kind: str, settings: Settings, module: Any) -> list[RunSpec]:
    """Tuning users are runs 0..R-1, test users R..2R-1: different people."""
    runs = runs_of(module, settings)
    n_queries = settings.queries or DEFAULT_QUERIES
    options = tuple(sorted(_options(cost_kind).items()))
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


def analyse(table: Table) -> dict[str, dict[str, Any]]:
    """Per domain: the tuned epsilon, the test users' stopping queries and reward curves."""
    out = {}
    for domain in table.domains:
        tune_m, tune_o = table.curves(domain, TUNING), table.curves(domain, TUNING, "objective")
        eps = np.array([tuned_epsilon(m, o) for m, o in zip(tune_m, tune_o, strict=True)])
        epsilon = float(np.nanmean(eps)) if np.isfinite(eps).any() else float("nan")
        test_o = table.curves(domain, TEST, "objective")[:, 1:]
        rewards = np.cumsum(test_o - epsilon, axis=1)
        stops = np.array([stopping_query(np.r_[np.nan, o], epsilon) for o in test_o])
        at_stop = np.array(
            [r[s - 1] if s > 0 else 0.0 for r, s in zip(rewards, stops, strict=True)]
        )
        best = np.maximum(rewards.max(axis=1), 0.0)
        out[domain] = {
            "epsilon": epsilon,
            "n_tuned": int(np.isfinite(eps).sum()),
            "stops": stops,
            "rewards": rewards,
            "at_stop": at_stop,
            "best": best,
        }
    return out


def figures(table: Table, out: Path) -> list[Path]:
    results = analyse(table)
    curves = {d: {"test users": r["rewards"]} for d, r in results.items()}
    stops = {d: r["stops"] for d, r in results.items()}
    return [stopping_figure(curves, stops, out / f"{NAME}.png", title=TITLE)]


def tables(table: Table) -> str:
    lines = [
        "## Optimal stopping",
        "",
        "| domain | tuned epsilon (users) | mean stopping query | reward at stop | best "
        "reward | ratio |",
        "|---|---|---|---|---|---|",
    ]
    for domain, r in analyse(table).items():
        ratio = r["at_stop"].mean() / r["best"].mean() if r["best"].mean() > 0 else float("nan")
        lines.append(
            f"| {domain} | {r['epsilon']:.4f} ({r['n_tuned']}) | "
            f"{r['stops'].mean():.1f} | {r['at_stop'].mean():.3f} | "
            f"{r['best'].mean():.3f} | {ratio:.2f} |"
        )
    return "\n".join(lines)


def findings(table: Table) -> list[Finding]:
    parts, supported = [], True
    for domain, r in analyse(table).items():
        best = r["best"].mean()
        ratio = r["at_stop"].mean() / best if best > 0 else 1.0
        supported &= ratio >= 0.9
        parts.append(f"{domain}: {ratio:.2f} of the best cumulative reward")
    return [
        Finding(
            "H9",
            "the stopping rule ends with near-optimal cumulative reward "
            "(>= 90 % of the best stopping point, mean over test users)",
            bool(supported and parts),
            "; ".join(parts),
        )
    ]
