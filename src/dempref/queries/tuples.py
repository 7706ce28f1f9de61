"""Queries of ``K > 2`` options from a trajectory set: K-tuples of distinct trajectories.

A trajectory set ``(N, d)`` gives two-option queries through its pairs
(:meth:`dempref.queries.sets.QuerySet.from_features`). Best-of-K and ranking
queries need ``K`` options; :func:`tuple_query_set` draws a seeded random
subset of the K-subsets of distinct trajectories and returns them as an
explicit query set (``QuerySet.from_queries``) together with the trajectory
indices of each query (:func:`trajectory_tuples`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dempref.errors import InputError
from dempref.queries.sets import QuerySet
from dempref.util._checks import as_float_array, check_positive_int
from dempref.util.seeding import RngLike, as_generator

DEFAULT_MAX_TUPLES = 20_000
"""Default number of K-tuples drawn from a trajectory set."""


def trajectory_tuples(
    n_trajectories: int, k: int, *, n_tuples: int = DEFAULT_MAX_TUPLES, rng: RngLike = 0
) -> np.ndarray:
    """Distinct K-subsets of ``range(n_trajectories)``, each sorted; ``(n, k)`` int64.

    All of them (in lexicographic order) when there are at most ``n_tuples``,
    else ``n_tuples`` distinct ones drawn uniformly with ``rng`` (sorted
    lexicographically, so the set does not depend on the draw order).

    Raises:
        InputError: if ``k < 2`` or there are fewer than ``k`` trajectories.
    """
    check_positive_int("k", k, minimum=2)
    check_positive_int("n_tuples", n_tuples)
    if n_trajectories < k:
        raise InputError(
            f"a query of K = {k} distinct trajectories needs at least {k} trajectories; "
            f"got {n_trajectories}."
        )
    total = math.comb(n_trajectories, k)
    if total <= n_tuples:
        from itertools import combinations

        return np.array(list(combinations(range(n_trajectories), k)), dtype=np.int64)
    generator = as_generator(rng)
    # Rows of K uniform indices, kept when distinct: memory O(n_tuples * k), whatever N.
    p_distinct = math.prod(1 - i / n_trajectories for i in range(k))
    found = np.zeros((0, k), dtype=np.int64)
    while len(found) < n_tuples:
        need = n_tuples - len(found)
        draw = min(max(64, int(2 * need / p_distinct)), 5_000_000 // k + 64)
        rows = np.sort(generator.integers(0, n_trajectories, size=(draw, k)), axis=1)
        rows = rows[np.all(np.diff(rows, axis=1) > 0, axis=1)]
        found = np.unique(np.concatenate([found, rows]), axis=0)
    keep = np.sort(generator.choice(len(found), size=n_tuples, replace=False))
    return found[keep]


def tuple_query_set(
    features: Any,
    k: int,
    *,
    n_tuples: int = DEFAULT_MAX_TUPLES,
    names: Any = None,
    rng: RngLike = 0,
    metadata: dict[str, str] | None = None,
) -> tuple[QuerySet, np.ndarray]:
    """Explicit ``K``-option queries of distinct trajectories of ``features`` ``(N, d)``.

    Returns:
        ``(query_set, tuples)``: the set, features ``(n, k, d)``, and the
        trajectory indices ``(n, k)`` of each query's options.
    """
    array = as_float_array("features", features, ndim=2, shape_hint="(n_trajectories, d)")
    tuples = trajectory_tuples(len(array), k, n_tuples=n_tuples, rng=rng)
    meta = dict(metadata or {})
    meta.setdefault("tuples", f"{len(tuples)} {k}-tuples of {len(array)} trajectories")
    return QuerySet.from_queries(array[tuples], names=names, metadata=meta), tuples
