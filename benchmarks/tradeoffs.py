"""Trade-offs per domain: the share of queries in which two features point opposite ways.

For each domain's query set (the app's sizes by default: 100,000 queries for LDS and
Driver, 2,000 for the simulator robots; generated and cached on first use) it prints,
per pair of features, the share of the set's queries in which both differ clearly and
in opposite directions (:func:`dempref.core.tradeoffs.opposite_shares`), and the same share
among the questions information gain chose in ``--sessions`` simulated sessions (weak
questions, beta = 1, random true weights, ``--questions`` each, no demonstration), so
that a pair the set has but the questions avoid shows. Pairs below ``--rare`` are
flagged.

Usage:
    python benchmarks/tradeoffs.py [--domains lds,driver,...] [--sessions 6] [--json OUT]
"""

from __future__ import annotations

import argparse
import itertools
import json
import time

import numpy as np

from dempref.core.choice import Weak
from dempref.core.tradeoffs import opposite_shares
from dempref.domains import domain_class
from dempref.learner import Learner
from dempref.learner_spec import LearnerSpec
from dempref.queries.generation import cached_query_set
from dempref.users import SimulatedUser

APP_SIZES = {"lds": 100_000, "driver": 100_000}
"""The app's query-set sizes (others: ``--sim-queries``, 2,000)."""


def selected_shares(query_set, scale, *, sessions: int, questions: int) -> np.ndarray:
    """The opposite shares among the queries chosen by information gain in simulated
    sessions of random users (seeded 0, 1, ...)."""
    chosen = []
    d = query_set.d
    for seed in range(sessions):
        weights = np.random.default_rng(seed).normal(size=d)
        user = SimulatedUser(weights / np.linalg.norm(weights), Weak(beta=1.0), rng=seed + 1)
        learner = Learner.from_spec(LearnerSpec(choice="weak", beta=1.0), query_set, rng=seed)
        history = learner.run(user, max_queries=questions)
        chosen += [query_set.query(record.index) for record in history.records]
    return opposite_shares(np.stack(chosen), scale)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--domains", default="lds,driver,lunar_lander,tosser,fetch")
    parser.add_argument("--sim-queries", type=int, default=2000)
    parser.add_argument("--sessions", type=int, default=6)
    parser.add_argument("--questions", type=int, default=12)
    parser.add_argument("--rare", type=float, default=0.05)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    report = {}
    for name in args.domains.split(","):
        start = time.perf_counter()
        n = APP_SIZES.get(name, args.sim_queries)
        query_set = cached_query_set(name, n, seed=0, jobs=1)
        scale = query_set.trajectory_features.std(axis=0)
        in_set = opposite_shares(query_set.chunk(0, query_set.n_queries), scale)
        chosen = (
            selected_shares(query_set, scale, sessions=args.sessions, questions=args.questions)
            if args.sessions
            else None
        )
        cls = domain_class(name)
        labels = [cls.feature_words(f).label for f in query_set.names]
        print(f"\n## {name}: {n:,} queries ({time.perf_counter() - start:.0f} s)\n")
        print("| features | opposite in the set | among the chosen questions |")
        print("|---|---|---|")
        rows = []
        for i, j in itertools.combinations(range(query_set.d), 2):
            flag = " (rare)" if in_set[i, j] < args.rare else ""
            picked = "" if chosen is None else f"{100 * chosen[i, j]:.1f} %"
            print(f"| {labels[i]} / {labels[j]} | {100 * in_set[i, j]:.1f} %{flag} | {picked} |")
            rows.append(
                {
                    "pair": [query_set.names[i], query_set.names[j]],
                    "set": float(in_set[i, j]),
                    "chosen": None if chosen is None else float(chosen[i, j]),
                }
            )
        report[name] = rows
    if args.json:
        with open(args.json, "w") as out:
            json.dump(report, out, indent=2)


if __name__ == "__main__":
    main()
