"""Query search: the best query of a candidate set under the belief.

Candidates are scored in chunks so memory stays bounded whatever the size of
the set, and the chunks are spread over a kept pool of threads (NumPy and the
fused kernels release the GIL). The scan runs in float32; every candidate whose float32
objective lies within ``RESCORE_TOLERANCE`` (relative) of the best is then
scored again in float64 by the NumPy path and the best of those is returned.
The float32 error is about 1e-6, a hundred times smaller than the tolerance,
so the result is the float64 argmax (ties go to the lowest index).

The scan uses a fused float32 kernel (:mod:`dempref.core.kernels`) where one
applies and numba is installed, and the NumPy path
(:meth:`dempref.core.objective.Objective.values`) otherwise; ``kernel=`` of
:func:`select_query` chooses. After a kernel's scan the
finalists are first scored by its float64 twin (fast where the finalists are
many, as for strict volume removal, whose values crowd near the trivial
query's 1/2), and only those within ``EXACT_TOLERANCE`` of its best go to the
NumPy reference: the result is still the NumPy float64 argmax.

What is maximized is an :class:`~dempref.core.objective.Objective` (value minus
cost, prepared once per selection); :func:`select_random` is the random
baseline, a uniform pick that scores nothing. Both take any candidate set
with the :class:`CandidateSet` shape (:class:`dempref.queries.sets.QuerySet` is
one), so this module does not import the query sets that select through it.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Protocol

import numpy as np

from dempref.core.kernels import FusedScorer
from dempref.core.objective import Objective, Selection
from dempref.core.stopping import ConstantCost, CostFunction
from dempref.errors import InputError
from dempref.util._checks import check_positive_int
from dempref.util.seeding import RngLike, as_generator

__all__ = [
    "DEFAULT_CHUNK",
    "EXACT_TOLERANCE",
    "KERNEL_CHUNK",
    "RESCORE_TOLERANCE",
    "CandidateSet",
    "Selection",
    "select_query",
    "select_random",
]

DEFAULT_CHUNK = 1024
KERNEL_CHUNK = 8192
"""Candidates per call of a fused kernel: it holds no ``(M, n)`` array, so chunks can be long."""
RESCORE_TOLERANCE = 1e-4
EXACT_TOLERANCE = 1e-10
"""Relative margin of the float64 kernel's finalists (its error is about 1e-15)."""


_POOLS: dict[int, ThreadPoolExecutor] = {}
_POOLS_LOCK = threading.Lock()


def _pool(threads: int) -> ThreadPoolExecutor:
    """The process's pool of ``threads`` scanning threads, made once and kept: starting
    threads for every selection cost about 10 ms each on a loaded machine. Selections
    running at once share it, so they use ``threads`` cores between them."""
    with _POOLS_LOCK:
        if threads not in _POOLS:
            _POOLS[threads] = ThreadPoolExecutor(threads, thread_name_prefix="dempref-search")
        return _POOLS[threads]


def _forget_pools() -> None:  # a forked child has none of its parent's threads
    _POOLS.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pools)


class CandidateSet(Protocol):
    """Candidate queries as the search reads them (a :class:`dempref.queries.sets.QuerySet`)."""

    @property
    def n_queries(self) -> int: ...

    @property
    def n_options(self) -> int: ...

    @property
    def d(self) -> int: ...

    def chunk(self, start: int, stop: int, dtype: Any = np.float64) -> np.ndarray: ...

    def take(self, indices: Any) -> np.ndarray: ...


def _excluded(n: int, exclude: Any) -> np.ndarray | None:
    """``(n,)`` mask of the excluded queries, or ``None`` when none is."""
    if exclude is None or not len(np.atleast_1d(exclude)):
        return None
    excluded = np.zeros(n, dtype=bool)
    excluded[np.asarray(exclude, dtype=np.int64)] = True
    if excluded.all():
        raise InputError("every query of the set is excluded; nothing is left to ask.")
    return excluded


def _scan_chunk(
    start: int,
    stop: int,
    query_set: CandidateSet,
    objective: Objective,
    excluded: np.ndarray | None,
    scorer: FusedScorer | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Candidates of one chunk within the tolerance of the chunk's best: (indices, objectives)."""
    if scorer is None:
        values = objective(query_set.chunk(start, stop, np.float32))
    elif objective.costs_depend_on_features:
        values = scorer.scan(start, stop) - objective.costs(
            query_set.chunk(start, stop, np.float32)
        )
    else:  # the features are only read inside the kernel
        values = scorer.scan(start, stop) - np.float32(objective.costs(query_set.take([start]))[0])
    if excluded is not None:
        values[excluded[start:stop]] = -np.inf
    top = values.max()
    if not np.isfinite(top):
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=values.dtype)
    near = np.flatnonzero(values >= top - _tolerance(top))
    return near + start, values[near]


def _map(pool: ThreadPoolExecutor | None, threads: int, fn: Any, items: list) -> list:
    """``fn`` over ``items`` in order, on the pool when there is more than one of each."""
    if pool is not None and threads > 1 and len(items) > 1:
        return list(pool.map(fn, items))
    return [fn(item) for item in items]


def _tolerance(best: float) -> float:
    return RESCORE_TOLERANCE * max(1.0, abs(float(best)))


def select_query(
    query_set: CandidateSet,
    objective: Objective,
    *,
    exclude: Any = None,
    chunk_size: int | None = None,
    n_threads: int | None = None,
    kernel: str = "auto",
) -> Selection:
    """The query of ``query_set`` maximizing ``objective`` (acquisition value minus cost).

    Args:
        query_set: the candidates.
        objective: the :class:`~dempref.core.objective.Objective` of this selection
            (its random draws, e.g. Thompson sampling's, were made when it was
            made, so the result does not depend on ``chunk_size`` or ``n_threads``).
        exclude: indices of queries not to ask (e.g. dropped ones).
        chunk_size: candidates scored at once; default :data:`DEFAULT_CHUNK`
            on the NumPy path (memory ``O(chunk_size * M)``) and
            :data:`KERNEL_CHUNK` with a fused kernel (memory ``O(chunk_size)``).
        n_threads: threads scanning chunks; default the number of CPUs (at most 4).
        kernel: ``"auto"`` (a fused kernel where one applies and numba is
            installed), ``"numba"`` (require it) or ``"numpy"`` (the NumPy
            path); see :mod:`dempref.core.kernels`. The result is the same.

    Returns:
        The :class:`~dempref.core.objective.Selection`.
    """
    objective.choice.check_options(query_set.n_options)
    if objective.d != query_set.d:
        raise InputError(
            f"belief samples have d = {objective.d} but the queries have "
            f"d = {query_set.d} features."
        )
    n = query_set.n_queries
    excluded = _excluded(n, exclude)
    scorer = objective.fused_scorer(query_set, kernel=kernel)
    if chunk_size is None:
        chunk_size = DEFAULT_CHUNK if scorer is None else KERNEL_CHUNK
    chunk_size = check_positive_int("chunk_size", chunk_size)
    starts = list(range(0, n, chunk_size))
    threads = (
        min(4, os.cpu_count() or 1)
        if n_threads is None
        else check_positive_int("n_threads", n_threads)
    )

    def scan(start: int) -> tuple[np.ndarray, np.ndarray]:
        return _scan_chunk(
            start, min(start + chunk_size, n), query_set, objective, excluded, scorer
        )

    pool = _pool(threads) if threads > 1 else None
    parts = _map(pool, threads, scan, starts)
    indices = np.concatenate([p[0] for p in parts])
    approx = np.concatenate([p[1] for p in parts])
    top = approx.max()
    finalists = indices[approx >= top - _tolerance(top)]  # ascending: chunks come in order
    if scorer is not None and len(finalists) > 1:
        blocks = [finalists[i : i + KERNEL_CHUNK] for i in range(0, len(finalists), KERNEL_CHUNK)]
        exact = np.concatenate(_map(pool, threads, scorer.exact, blocks))
        exact -= objective.costs(query_set.take(finalists))
        best = exact.max()
        finalists = finalists[exact >= best - EXACT_TOLERANCE * max(1.0, abs(float(best)))]
    values = np.concatenate(
        [
            objective.values(query_set.take(finalists[i : i + DEFAULT_CHUNK]))
            for i in range(0, len(finalists), DEFAULT_CHUNK)
        ]
    )
    costs = objective.costs(query_set.take(finalists))
    best = int(np.argmax(values - costs))
    return Selection(
        int(finalists[best]),
        float(values[best]),
        float(costs[best]),
        float(values[best] - costs[best]),
    )


def select_random(
    query_set: CandidateSet,
    *,
    cost: CostFunction | None = None,
    exclude: Any = None,
    rng: RngLike = None,
) -> Selection:
    """The random baseline: a query of ``query_set`` drawn uniformly, value 0.

    One draw of ``rng`` (``integers``) among the queries not excluded.

    Args:
        query_set: the candidates.
        cost: cost function ``(n, K, d) -> (n,)``; default zero.
        exclude: indices of queries not to ask.
        rng: Generator or seed of the draw.

    Returns:
        The :class:`~dempref.core.objective.Selection`: value 0, objective ``-cost``.
    """
    cost = cost or ConstantCost(0.0)
    n = query_set.n_queries
    excluded = _excluded(n, exclude)
    generator = as_generator(rng)
    if excluded is None:
        index = int(generator.integers(n))
    else:
        allowed = np.flatnonzero(~excluded)
        index = int(allowed[generator.integers(len(allowed))])
    c = float(cost(query_set.take([index]))[0])
    return Selection(index, 0.0, c, -c)
