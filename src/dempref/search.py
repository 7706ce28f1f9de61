"""Query search: the best query of a candidate set under the belief.

Candidates are scored in chunks so memory stays bounded whatever the size of
the set, and the chunks are spread over a kept pool of threads (NumPy and the
fused kernels release the GIL). The scan runs in float32; every candidate whose float32
objective lies within ``RESCORE_TOLERANCE`` (relative) of the best is then
scored again in float64 by the NumPy path and the best of those is returned.
The float32 error is about 1e-6, a hundred times smaller than the tolerance,
so the result is the float64 argmax (ties go to the lowest index).

The scan uses a fused float32 kernel (:mod:`dempref.kernels`) where one
applies and numba is installed, and the NumPy path (:func:`score`) otherwise;
``kernel=`` of :func:`select_query` chooses. After a kernel's scan the
finalists are first scored by its float64 twin (fast where the finalists are
many, as for strict volume removal, whose values crowd near the trivial
query's 1/2), and only those within ``EXACT_TOLERANCE`` of its best go to the
NumPy reference: the result is still the NumPy float64 argmax.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from dempref._checks import check_positive_int
from dempref.acquisition import Acquisition
from dempref.belief import BeliefSamples
from dempref.choice import ChoiceModel
from dempref.errors import InputError
from dempref.kernels import FusedScorer, fused_scorer
from dempref.queries import QuerySet
from dempref.seeding import RngLike, as_generator
from dempref.stopping import ConstantCost, CostFunction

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


@dataclass(frozen=True)
class Selection:
    """The chosen query.

    Attributes:
        index: index of the query in the set.
        value: its acquisition value (bits for information gain).
        cost: its cost.
        objective: ``value - cost``, the quantity maximized.
    """

    index: int
    value: float
    cost: float
    objective: float


def answer_probabilities(
    samples: BeliefSamples, features: np.ndarray, choice: ChoiceModel
) -> tuple[np.ndarray, np.ndarray]:
    """``(p, log_p)`` of shape ``(M, n, A)`` for queries ``(n, K, d)`` under the samples."""
    dtype = features.dtype
    params = {k: v.astype(dtype) for k, v in samples.choice_params().items()}
    log_p = choice.log_probs(samples.weights.astype(dtype, copy=False), features, **params)
    return np.exp(log_p), log_p


def score(
    samples: BeliefSamples,
    features: np.ndarray,
    choice: ChoiceModel,
    acquisition: Acquisition,
    *,
    context: Any = None,
) -> np.ndarray:
    """Acquisition values ``(n,)`` of explicit queries ``(n, K, d)``, unchunked, in their dtype.

    ``context`` is the acquisition's per-selection context
    (``acquisition.context(samples, rng)``); for functions with a ``prepare``
    step it must be given, and it is computed once for all chunks of a scan.
    """
    if acquisition.is_random:
        raise InputError("the random acquisition has no per-query value to score.")
    if acquisition.prepare is not None and context is None:
        raise InputError(
            f"the {acquisition.name!r} acquisition needs its `context`; pass "
            "context=acquisition.context(samples, rng)."
        )
    p = log_p = None
    if acquisition.needs_probabilities:
        p, log_p = answer_probabilities(samples, features, choice)
    return acquisition.values(p, log_p, features, context)


def _scan_chunk(
    start: int,
    stop: int,
    query_set: QuerySet,
    samples: BeliefSamples,
    choice: ChoiceModel,
    acquisition: Acquisition,
    cost: CostFunction,
    excluded: np.ndarray | None,
    context: Any = None,
    scorer: FusedScorer | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Candidates of one chunk within the tolerance of the chunk's best: (indices, objectives)."""
    if scorer is None:
        features = query_set.chunk(start, stop, np.float32)
        objective = score(samples, features, choice, acquisition, context=context) - cost(features)
    elif getattr(cost, "depends_on_features", True):
        objective = scorer.scan(start, stop) - cost(query_set.chunk(start, stop, np.float32))
    else:  # the features are only read inside the kernel
        objective = scorer.scan(start, stop) - np.float32(cost(query_set.take([start]))[0])
    if excluded is not None:
        objective[excluded[start:stop]] = -np.inf
    top = objective.max()
    if not np.isfinite(top):
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=objective.dtype)
    near = np.flatnonzero(objective >= top - _tolerance(top))
    return near + start, objective[near]


def _map(pool: ThreadPoolExecutor | None, threads: int, fn: Any, items: list) -> list:
    """``fn`` over ``items`` in order, on the pool when there is more than one of each."""
    if pool is not None and threads > 1 and len(items) > 1:
        return list(pool.map(fn, items))
    return [fn(item) for item in items]


def _tolerance(best: float) -> float:
    return RESCORE_TOLERANCE * max(1.0, abs(float(best)))


def select_query(
    query_set: QuerySet,
    samples: BeliefSamples,
    choice: ChoiceModel,
    acquisition: Acquisition,
    *,
    cost: CostFunction | None = None,
    exclude: Any = None,
    rng: RngLike = None,
    chunk_size: int | None = None,
    n_threads: int | None = None,
    kernel: str = "auto",
) -> Selection:
    """The query of ``query_set`` maximizing ``acquisition - cost`` under ``samples``.

    Args:
        query_set: the candidates.
        samples: belief samples.
        choice: the human choice model.
        acquisition: the acquisition function.
        cost: cost function ``(n, K, d) -> (n,)``; default zero.
        exclude: indices of queries not to ask (e.g. dropped ones).
        rng: randomness for the random baseline and for acquisitions that
            draw (Thompson sampling): drawn once per selection, so the result
            does not depend on ``chunk_size`` or ``n_threads``.
        chunk_size: candidates scored at once; default :data:`DEFAULT_CHUNK`
            on the NumPy path (memory ``O(chunk_size * M)``) and
            :data:`KERNEL_CHUNK` with a fused kernel (memory ``O(chunk_size)``).
        n_threads: threads scanning chunks; default the number of CPUs (at most 4).
        kernel: ``"auto"`` (a fused kernel where one applies and numba is
            installed), ``"numba"`` (require it) or ``"numpy"`` (the NumPy
            path); see :mod:`dempref.kernels`. The result is the same.

    Returns:
        The :class:`Selection`; for the random baseline, a uniform pick with
        value 0.
    """
    cost = cost or ConstantCost(0.0)
    choice.check_options(query_set.n_options)
    if samples.weights.shape[1] != query_set.d:
        raise InputError(
            f"belief samples have d = {samples.weights.shape[1]} but the queries have "
            f"d = {query_set.d} features."
        )
    n = query_set.n_queries
    excluded = None
    if exclude is not None and len(np.atleast_1d(exclude)):
        excluded = np.zeros(n, dtype=bool)
        excluded[np.asarray(exclude, dtype=np.int64)] = True
        if excluded.all():
            raise InputError("every query of the set is excluded; nothing is left to ask.")
    if acquisition.is_random:
        allowed = np.flatnonzero(~excluded) if excluded is not None else None
        generator = as_generator(rng)
        index = int(
            allowed[generator.integers(len(allowed))]
            if allowed is not None
            else generator.integers(n)
        )
        c = float(cost(query_set.take([index]))[0])
        return Selection(index, 0.0, c, -c)

    context = acquisition.context(samples, as_generator(rng))
    scorer = fused_scorer(query_set, samples, choice, acquisition, kernel=kernel)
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
            start,
            min(start + chunk_size, n),
            query_set,
            samples,
            choice,
            acquisition,
            cost,
            excluded,
            context,
            scorer,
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
        exact -= cost(query_set.take(finalists))
        best = exact.max()
        finalists = finalists[exact >= best - EXACT_TOLERANCE * max(1.0, abs(float(best)))]
    values = np.concatenate(
        [
            score(
                samples,
                query_set.take(finalists[i : i + DEFAULT_CHUNK]),
                choice,
                acquisition,
                context=context,
            )
            for i in range(0, len(finalists), DEFAULT_CHUNK)
        ]
    )
    costs = cost(query_set.take(finalists))
    best = int(np.argmax(values - costs))
    return Selection(
        int(finalists[best]),
        float(values[best]),
        float(costs[best]),
        float(values[best] - costs[best]),
    )
