"""A query set seen in the feature space of a GP reward, chunk by chunk.

:class:`FeatureMappedQueries` wraps a discrete :class:`~dempref.queries.sets.QuerySet`
(explicit queries, or pairs of a trajectory set) and presents every query's
options as ``z(Phi)`` ``(K, D)``: what :func:`dempref.core.search.select_query` and
:mod:`dempref.queries.batch` read (``n_queries``, ``n_options``, ``d``, ``chunk``,
``take``), so the existing search scores GP rewards unchanged. It is a
:class:`~dempref.queries.sets.QuerySource`: :meth:`~FeatureMappedQueries.select`
maximizes an :class:`~dempref.core.objective.Objective` bound to samples of ``v``
(``d = D``), and :meth:`~FeatureMappedQueries.select_random` draws as the
wrapped set would. Indices and options are the wrapped set's.

Nothing of size ``n_queries x D`` is kept: explicit queries are mapped one
chunk at a time; a trajectory set's ``z`` is computed once per trajectory and
kept when it fits in :data:`CACHE_BYTES` (its pairs then index it, as the
wrapped set indexes ``Phi``), and mapped per chunk otherwise.

Only costs that ignore the features (:class:`~dempref.core.stopping.ConstantCost`)
can be used: the search hands a cost the features it scores, here ``z``, while
a query-dependent cost such as the interpretability cost is defined on ``Phi``.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from dempref.core.objective import Objective, Selection
from dempref.core.search import select_query, select_random
from dempref.core.stopping import ConstantCost, CostFunction
from dempref.errors import InputError
from dempref.queries.sets import QuerySet
from dempref.rewards.gp.features import RandomFeatures
from dempref.util.seeding import RngLike

CACHE_BYTES = 256 * 2**20
"""Largest float32 ``z`` of a trajectory set kept in memory (256 MiB)."""


class FeatureMappedQueries:
    """A :class:`~dempref.queries.sets.QuerySet` whose features are ``z(Phi)`` of a GP reward.

    Args:
        source: the discrete query set.
        features: the random features ``z`` (fitted on ``source.d`` features), kept as
            ``feature_map``.
        cache_bytes: keep a trajectory set's float32 ``z`` when it is at most this big.
    """

    def __init__(
        self, source: QuerySet, features: RandomFeatures, *, cache_bytes: int = CACHE_BYTES
    ) -> None:
        for name in ("chunk", "take", "n_queries"):
            if not hasattr(source, name):
                raise InputError(
                    "a GP reward needs a discrete query set (explicit queries or pairs of a "
                    f"trajectory set); {type(source).__name__} has no `{name}`."
                )
        if features.d != source.d:
            raise InputError(
                f"the GP reward was fitted on d = {features.d} features but the queries have "
                f"d = {source.d}."
            )
        self.source = source
        self.feature_map = features
        self.cache_bytes = cache_bytes

    # ----- sizes --------------------------------------------------------------------------
    @property
    def n_queries(self) -> int:
        """Number of candidate queries (the wrapped set's)."""
        return self.source.n_queries

    def __len__(self) -> int:
        return self.n_queries

    @property
    def n_options(self) -> int:
        """Options per query ``K``."""
        return self.source.n_options

    @property
    def d(self) -> int:
        """Dimension ``D`` of the mapped features."""
        return self.feature_map.n_features

    # ----- mapped features ----------------------------------------------------------------
    @cached_property
    def _trajectory_z(self) -> np.ndarray | None:
        """float32 ``z`` ``(N, D)`` of a trajectory set, or None (explicit queries, too big)."""
        pairs = getattr(self.source, "pairs", None)
        if pairs is None:
            return None
        size = len(self.source.features) * self.d * 4
        if size > self.cache_bytes:
            return None
        return self.feature_map(self.source.features, np.float32)

    def chunk(self, start: int, stop: int, dtype: Any = np.float64) -> np.ndarray:
        """``z``-features of queries ``start .. stop - 1``, ``(stop - start, K, D)``."""
        cached = self._trajectory_z
        if cached is not None and np.dtype(dtype) == np.float32:
            return cached[self.source.pairs[start:stop]]
        return self.feature_map(self.source.chunk(start, stop), dtype)

    def take(self, indices: Any) -> np.ndarray:
        """float64 ``z``-features of the queries at ``indices``, ``(len(indices), K, D)``."""
        return self.feature_map(self.source.take(indices))

    def query(self, index: int) -> np.ndarray:
        """float64 ``z``-features of one query, ``(K, D)``."""
        return self.feature_map(self.source.query(index))

    def options(self, index: int) -> tuple[int, ...]:
        """Trajectory indices of a query's options (the wrapped set's)."""
        return self.source.options(index)

    @property
    def trajectory_features(self) -> np.ndarray:
        """``z`` of every trajectory of the wrapped set, ``(n_trajectories, D)``."""
        return self.feature_map(self.source.trajectory_features)

    def reference_trajectories(self, n: int, *, rng: RngLike = None) -> np.ndarray:
        """``z`` ``(min(n, N), D)`` of the wrapped set's reference trajectories."""
        return self.feature_map(self.source.reference_trajectories(n, rng=rng))

    # ----- the QuerySource protocol -------------------------------------------------------
    def select(
        self,
        objective: Objective,
        *,
        exclude: Sequence[int] | None = None,
        rng: RngLike = None,
        n_threads: int | None = None,
    ) -> Selection:
        """The query maximizing ``objective`` (bound to samples of ``v``, ``d = D``):
        :func:`dempref.core.search.select_query` on the mapped set. ``rng``: unused, as for
        :meth:`dempref.queries.sets.QuerySet.select`."""
        check_cost(objective.cost)
        # The search already spreads chunks over threads; BLAS threads on top of them
        # (z is wide enough for OpenBLAS to start its own) made a scan ~10x slower here.
        with threadpool_limits(limits=1, user_api="blas"):
            # The fused kernels read a set's own feature arrays; z exists only per chunk.
            return select_query(
                self, objective, exclude=exclude, n_threads=n_threads, kernel="numpy"
            )

    def select_random(
        self,
        cost: CostFunction | None = None,
        *,
        exclude: Sequence[int] | None = None,
        rng: RngLike = None,
    ) -> Selection:
        """A query drawn uniformly: :func:`dempref.core.search.select_random` (the same draw as
        on the wrapped set)."""
        check_cost(cost)
        return select_random(self, cost=cost, exclude=exclude, rng=rng)


def check_cost(cost: CostFunction | None) -> None:
    """Refuse costs that read a query's features (they would get ``z`` instead of ``Phi``)."""
    if cost is not None and not isinstance(cost, ConstantCost):
        raise InputError(
            f"a GP reward supports only a constant query cost; got {type(cost).__name__}, "
            "which is defined on the trajectory features Phi while the search scores z(Phi). "
            "Use dempref.core.stopping.ConstantCost."
        )
