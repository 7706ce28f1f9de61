"""Benchmarks of the GP reward against plain references (``dempref bench --reward gp``).

Each figure is the best of a few repetitions, next to a plain reference of the same
computation in the same run:

* one query selection by information gain (weak and strict queries) over random
  two-option queries (``d = 4``) with ``D`` random features and ``M = 100`` samples,
  through :class:`~dempref.rewards.gp.source.FeatureMappedQueries` (chunked, float32 scan,
  float64 rescoring), against materializing ``z`` of every option in float64 and
  evaluating eq. (IG2) by :func:`dempref.bench.naive.best_query` (float64, the formula as
  written);
* one belief update (a warm-started :class:`~dempref.rewards.gp.belief.GaussianBelief` sample
  with the learner's settings) after one demonstration, normalized over 1,000
  trajectories, and 25 weak answers, against a single-chain random-walk
  Metropolis–Hastings with the authors' settings (burn-in 1000, thinning 50) on the
  same posterior.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from dempref.bench import naive
from dempref.bench.compare import _best_time, load_average, reference_update
from dempref.core.acquisition import get_acquisition
from dempref.core.belief import BeliefSamples
from dempref.core.choice import Strict, Weak
from dempref.core.objective import Objective
from dempref.queries.sets import QuerySet
from dempref.rewards.gp.belief import GP_SAMPLER, GaussianBelief
from dempref.rewards.gp.features import RandomFeatures
from dempref.rewards.gp.source import FeatureMappedQueries


def bench_gp_selection(
    n_queries: int = 100_000,
    n_features: int = 200,
    n_samples: int = 100,
    *,
    repeat: int = 3,
    seed: int = 0,
    reference: bool = True,
) -> list[dict[str, Any]]:
    """Time selection by information gain over ``n_queries`` queries in ``z``-space."""
    rng = np.random.default_rng(seed)
    query_set = QuerySet.from_queries(rng.standard_normal((n_queries, 2, 4)))
    features = RandomFeatures.fit(
        query_set.reference_trajectories(2_000, rng=0), n_features=n_features, rng=seed
    )
    source = FeatureMappedQueries(query_set, features)
    samples = BeliefSamples(rng.standard_normal((n_samples, n_features)))
    acquisition = get_acquisition("information")
    rows = []
    for model in (Weak(beta=5.0), Strict(beta=5.0)):
        load = load_average()
        seconds, selection = _best_time(
            lambda m=model: source.select(Objective(samples, m, acquisition)), repeat
        )
        row = {
            "operation": f"select information {model.name}, GP reward (D={n_features}, "
            f"M={n_samples})",
            "n_queries": n_queries,
            "seconds": seconds,
            "cpus": os.cpu_count(),
            "load": load,
        }
        if reference:

            def materialized(m: Any = model) -> int:
                with threadpool_limits(limits=1, user_api="blas"):
                    z = features(query_set.features)  # (n, 2, D) float64, all at once
                    return naive.best_query(z, samples.weights, m, "information")

            ref_seconds, ref_index = _best_time(materialized, 1)
            row.update(
                reference_seconds=ref_seconds,
                speedup=ref_seconds / seconds,
                same_choice=bool(ref_index == selection.index),
            )
        rows.append(row)
    return rows


def bench_gp_update(
    n_answers: int = 25,
    n_features: int = 200,
    *,
    repeat: int = 5,
    seed: int = 0,
    reference: bool = True,
) -> dict[str, Any]:
    """Time one warm-started GP belief update after a demonstration and ``n_answers``."""
    rng = np.random.default_rng(seed)
    trajectories = rng.standard_normal((2_000, 4))
    features = RandomFeatures.fit(trajectories, n_features=n_features, rng=seed)
    truth = np.sin(2 * trajectories[:, 0]) + trajectories[:, 1] ** 2
    belief = GaussianBelief(  # a fixed beta_D: the reference samples v alone
        n_features, Weak(beta=5.0), beta_demo=5.0, demo_normalizer=features(trajectories[:1000])
    )
    belief = belief.with_demonstrations(features(trajectories[np.argmax(truth)]))
    for _ in range(n_answers):
        i, j = rng.choice(len(trajectories), 2, replace=False)
        belief = belief.with_answer(features(trajectories[[i, j]]), int(truth[j] > truth[i]))
    settings = GP_SAMPLER
    previous = belief.sample(settings, rng=1)
    load = load_average()
    seconds, samples = _best_time(lambda: belief.sample(settings, rng=2, init=previous), repeat)
    row = {
        "operation": f"belief update, GP reward ({n_answers} answers + 1 demonstration over 1,000 "
        f"trajectories, D={n_features}, M={settings.n_samples}, {settings.n_chains} chains, "
        f"burn-in {settings.burn_in}, thin {settings.thin}, warm start)",
        "seconds": seconds,
        "ess": samples.ess,
        "cpus": os.cpu_count(),
        "load": load,
    }
    if reference:

        def single_chain() -> np.ndarray:
            with threadpool_limits(limits=1, user_api="blas"):
                return reference_update(belief, settings.n_samples, rng)

        ref_seconds, _ = _best_time(single_chain, 1)
        row.update(reference_seconds=ref_seconds, speedup=ref_seconds / seconds)
    return row


def bench_gp(
    n_queries: int = 100_000,
    n_features: int = 200,
    *,
    reference: bool = True,
    on_step: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Every GP figure: the two selections and the update (``on_step(operation)`` is called
    as each part starts)."""
    if on_step is not None:
        on_step("GP selections")
    rows = bench_gp_selection(n_queries, n_features, reference=reference)
    if on_step is not None:
        on_step("GP belief update")
    rows.append(bench_gp_update(n_features=n_features, reference=reference))
    return rows
