"""Alignment at 5/10/20 queries and seconds per selection for every acquisition function.

Usage::

    python benchmarks/compare_acquisitions.py [--seeds 5] [--queries 20] [--out FILE.md]

Two query sets: ``examples/synthetic.npz`` (300 trajectories, 44,850 pairs)
and Driver (20,000 generated queries, ``dempref.queries.generation.cached_query_set``).
Simulated users answer strict two-option queries (beta = 1); the learner
assumes the same model; 100 belief samples; one random user per seed (the
same users for every acquisition). Prints a Markdown table (mean ± standard
error over seeds).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from dempref.core.acquisition import ACQUISITIONS
from dempref.core.strategies import STRATEGY_NAMES
from dempref.learner_spec import LearnerSpec
from dempref.queries.sets import QuerySet
from dempref.simulation import SimulationConfig, simulate
from dempref.users import DEFAULT_BETA

ROOT = Path(__file__).resolve().parents[1]


def query_sets(include_driver: bool) -> dict[str, QuerySet]:
    sets = {"synthetic": QuerySet.load(ROOT / "examples" / "synthetic.npz")}
    if include_driver:
        from dempref.queries.generation import cached_query_set

        sets["driver"] = cached_query_set("driver", 20_000)
    return sets


def run(name: str, query_set: QuerySet, acquisition: str, seeds: int, n_queries: int) -> dict:
    curves, selects = [], []
    for seed in range(seeds):
        learner = LearnerSpec(choice="strict", acquisition=acquisition, beta=DEFAULT_BETA)
        config = SimulationConfig(learner=learner, n_queries=n_queries)
        result = simulate(query_set, config, seed=seed)
        curves.append(result.alignment)
        selects.extend(r["seconds_select"] for r in result.records)
    curves_array = np.array(curves)
    return {
        "set": name,
        "acquisition": acquisition,
        "curves": curves_array,
        "seconds_select": float(np.mean(selects)),
    }


def time_selections(query_set: QuerySet, repeats: int = 5) -> list[str]:
    """Seconds per selection (median of ``repeats``) for each acquisition and batch method.

    The belief: 100 samples after 10 random strict answers of a fixed user.
    """
    from dempref.core.acquisition import get_acquisition
    from dempref.core.belief import Belief, SamplerSettings
    from dempref.core.choice import Strict
    from dempref.core.objective import Objective
    from dempref.core.search import select_query, select_random
    from dempref.queries.batch import BATCH_METHODS, select_batch
    from dempref.users import SimulatedUser

    rng = np.random.default_rng(0)
    user = SimulatedUser.random(query_set.d, Strict(), rng=1)
    belief = Belief(query_set.d, Strict())
    for index in rng.choice(query_set.n_queries, 10, replace=False):
        belief = belief.with_answer(query_set.query(index), user(query_set.query(index)))
    samples = belief.sample(SamplerSettings(), rng=2)

    def median_seconds(call) -> float:
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            call()
            times.append(time.perf_counter() - start)
        return float(np.median(times))

    rows = []
    for name, acquisition in ACQUISITIONS.items():
        seconds = median_seconds(
            lambda a=acquisition: select_query(query_set, Objective(samples, Strict(), a, rng=3))
        )
        rows.append(f"| {name} | one query | {seconds:.4f} |")
    seconds = median_seconds(lambda: select_random(query_set, rng=3))
    rows.append(f"| random | one query | {seconds:.4f} |")
    information = get_acquisition("information")
    for method in BATCH_METHODS:
        seconds = median_seconds(
            lambda m=method: select_batch(
                query_set, Objective(samples, Strict(), information), batch_size=10, method=m
            )
        )
        rows.append(f"| information | batch of 10 by {method} (B = 100) | {seconds:.4f} |")
    return rows


def cell(values: np.ndarray) -> str:
    se = values.std(ddof=1) / np.sqrt(len(values)) if len(values) > 1 else 0.0
    return f"{values.mean():.3f} ± {se:.3f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--queries", type=int, default=20)
    parser.add_argument("--no-driver", action="store_true")
    parser.add_argument("--acquisitions", default=",".join(STRATEGY_NAMES))
    parser.add_argument("--out", default=None, help="also write the table to this file")
    parser.add_argument(
        "--timing", action="store_true", help="only time selections (fixed belief, M = 100)"
    )
    args = parser.parse_args(argv)
    if args.timing:
        for name, query_set in query_sets(not args.no_driver).items():
            print(f"\n{name} ({query_set.n_queries} queries)\n")
            print("| acquisition | selection | seconds |\n| --- | --- | --- |")
            print("\n".join(time_selections(query_set)))
        return 0
    checkpoints = [q for q in (5, 10, 20) if q <= args.queries]
    header = (
        "| set | acquisition | "
        + " | ".join(f"alignment @{q}" for q in checkpoints)
        + " | s / selection |"
    )
    lines = [header, "|" + " --- |" * (3 + len(checkpoints))]
    start = time.perf_counter()
    for name, query_set in query_sets(not args.no_driver).items():
        for acquisition in args.acquisitions.split(","):
            row = run(name, query_set, acquisition, args.seeds, args.queries)
            cells = [cell(row["curves"][:, q]) for q in checkpoints]
            line = (
                f"| {name} ({query_set.n_queries} queries) | {acquisition} | "
                + " | ".join(cells)
                + f" | {row['seconds_select']:.4f} |"
            )
            lines.append(line)
            print(line, file=sys.stderr, flush=True)
    table = "\n".join(lines)
    footer = (
        f"\n\n{args.seeds} seeds (one random user each), strict queries, beta = 1, "
        f"M = 100 samples; total {time.perf_counter() - start:.0f} s."
    )
    print(table + footer)
    if args.out:
        Path(args.out).write_text(table + footer + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
