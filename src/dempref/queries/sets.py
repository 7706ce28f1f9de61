"""Query sets: the candidate queries a learner chooses from.

A query set is either

* explicit queries, features of shape ``(n_queries, K, d)``, or
* a trajectory set, features of shape ``(n_trajectories, d)``, whose pairs
  of distinct trajectories are the candidate two-option queries (all pairs, or
  a seeded random subset when there are too many).

Files are ``.npz`` archives holding ``queries`` or ``features`` (exactly one),
and optionally ``params`` (the trajectories' parameters, same leading shape),
``names`` (feature names, ``(d,)`` strings) and ``pairs`` (``(n, 2)`` indices
into ``features``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from dempref.core.objective import Objective, Selection
from dempref.core.search import select_query, select_random
from dempref.core.stopping import CostFunction
from dempref.errors import InputError
from dempref.util._checks import as_float_array, check_feature_scale, check_positive_int
from dempref.util.archives import read_npz
from dempref.util.files import atomic_write
from dempref.util.seeding import RngLike, as_generator

DEFAULT_MAX_PAIRS = 500_000
"""Beyond this many pairs, a trajectory set's pairs are a random subset."""


@runtime_checkable
class QuerySource(Protocol):
    """Where a learner's queries come from: a discrete :class:`QuerySet` (its pairs or
    K-tuples), or a source that optimizes each query anew
    (:class:`dempref.queries.continuous.ContinuousQueries`).

    ``select`` maximizes an :class:`~dempref.core.objective.Objective`;
    ``select_random`` is the random baseline. Both return a
    :class:`~dempref.core.objective.Selection` whose ``index`` then names the query
    in ``query`` and ``options``. ``exclude`` lists queries not to ask again
    (the learner's history, not part of the objective), ``rng`` is the
    source's own randomness (the random pick, or the random starts of an
    optimizer) and ``n_threads`` bounds the threads a selection may use
    (``None``: the source's default).
    """

    @property
    def n_options(self) -> int:
        """Options per query ``K``."""
        ...

    @property
    def d(self) -> int:
        """Feature dimension."""
        ...

    @property
    def trajectory_features(self) -> np.ndarray:
        """Features ``(n_trajectories, d)`` of the trajectories that ``options`` index."""
        ...

    def reference_trajectories(self, n: int, *, rng: RngLike = None) -> np.ndarray:
        """Features ``(<= n, d)`` of trajectories a demonstration is compared with."""
        ...

    def query(self, index: int) -> np.ndarray:
        """Features ``(K, d)`` of query ``index``."""
        ...

    def options(self, index: int) -> tuple[int, ...]:
        """Trajectory indices of a query's options (into ``trajectory_features``)."""
        ...

    def select(
        self,
        objective: Objective,
        *,
        exclude: Sequence[int] | None = None,
        rng: RngLike = None,
        n_threads: int | None = None,
    ) -> Selection:
        """The query maximizing ``objective``."""
        ...

    def select_random(
        self,
        cost: CostFunction | None = None,
        *,
        exclude: Sequence[int] | None = None,
        rng: RngLike = None,
    ) -> Selection:
        """A query drawn uniformly with ``rng`` (the random baseline), value 0."""
        ...


def _pair_from_index(k: np.ndarray, n: int) -> np.ndarray:
    """Map linear indices ``k`` of the pairs ``i < j`` of ``n`` items to ``(i, j)``."""
    # Row i starts at s(i) = i*n - i*(i+1)/2; invert the quadratic, then fix rounding.
    i = np.floor((2 * n - 1 - np.sqrt((2 * n - 1) ** 2 - 8 * k.astype(np.float64))) / 2)
    i = i.astype(np.int64)
    start = i * n - i * (i + 1) // 2
    i = np.where(k < start, i - 1, i)
    start = i * n - i * (i + 1) // 2
    nxt = (i + 1) * n - (i + 1) * (i + 2) // 2
    i = np.where(k >= nxt, i + 1, i)
    start = i * n - i * (i + 1) // 2
    j = k - start + i + 1
    return np.stack([i, j], axis=1)


def trajectory_pairs(
    n_trajectories: int, *, max_pairs: int | None = DEFAULT_MAX_PAIRS, rng: RngLike = 0
) -> np.ndarray:
    """Pairs ``(i, j)``, ``i < j``, of a trajectory set; ``(n_pairs, 2)`` int64.

    All pairs when there are at most ``max_pairs`` of them, else ``max_pairs``
    distinct pairs drawn uniformly with ``rng`` (sorted).
    """
    if n_trajectories < 2:
        raise InputError(
            f"a trajectory set needs at least 2 trajectories to form a query; got {n_trajectories}."
        )
    total = n_trajectories * (n_trajectories - 1) // 2
    if max_pairs is None or total <= max_pairs:
        i, j = np.triu_indices(n_trajectories, k=1)
        return np.stack([i, j], axis=1).astype(np.int64)
    generator = as_generator(rng)
    if max_pairs <= total // 2:
        chosen = _distinct_indices(generator, total, max_pairs)
    else:  # most pairs: draw the ones left out (a uniform subset's complement is one too)
        keep = np.ones(total, dtype=bool)
        keep[_distinct_indices(generator, total, total - max_pairs)] = False
        chosen = np.flatnonzero(keep)
    return _pair_from_index(chosen, n_trajectories)


def _distinct_indices(generator: np.random.Generator, total: int, size: int) -> np.ndarray:
    """``size`` distinct integers drawn uniformly from ``[0, total)``, sorted.

    With ``size <= total / 2`` each redraw round keeps at least half of what it draws.
    """
    chosen = np.unique(generator.integers(0, total, size=size))
    while len(chosen) < size:
        extra = generator.integers(0, total, size=size - len(chosen))
        chosen = np.unique(np.concatenate([chosen, extra]))
    return chosen


@dataclass(frozen=True, eq=False)
class QuerySet:
    """Candidate queries, from explicit queries or from pairs of a trajectory set.

    Build one with :meth:`from_queries`, :meth:`from_features` or :meth:`load`.

    Attributes:
        features: ``(n_queries, K, d)`` explicit queries, or ``(N, d)``
            trajectory features when ``pairs`` is set.
        pairs: ``(n_queries, 2)`` indices into ``features``, or ``None``.
        params: parameters of the trajectories (leading shape as ``features``), optional.
        names: feature names, optional.
        metadata: free-form strings stored with the file (domain, seed, ...).
    """

    features: np.ndarray
    pairs: np.ndarray | None = None
    params: np.ndarray | None = None
    names: tuple[str, ...] | None = None
    metadata: dict[str, str] = field(default_factory=dict)

    # ----- construction -------------------------------------------------------------
    @classmethod
    def from_queries(
        cls,
        queries: Any,
        *,
        params: Any = None,
        names: Any = None,
        metadata: dict[str, str] | None = None,
    ) -> QuerySet:
        """A set of explicit queries, ``queries`` of shape ``(n_queries, K, d)``."""
        features = as_float_array("queries", queries, ndim=3, shape_hint="(n_queries, K, d)")
        check_feature_scale("queries", features)
        if features.shape[1] < 2:
            raise InputError(
                f"`queries` must have K >= 2 options per query; got shape {features.shape}."
            )
        return cls(
            features,
            None,
            _check_params(params, features.shape[:2]),
            _check_names(names, features.shape[-1]),
            dict(metadata or {}),
        )

    @classmethod
    def from_features(
        cls,
        features: Any,
        *,
        params: Any = None,
        names: Any = None,
        pairs: Any = None,
        max_pairs: int | None = DEFAULT_MAX_PAIRS,
        rng: RngLike = 0,
        metadata: dict[str, str] | None = None,
    ) -> QuerySet:
        """A trajectory set ``(N, d)`` whose pairs are the candidate queries.

        Args:
            features: ``(N, d)`` trajectory features.
            params: ``(N, p)`` trajectory parameters, optional.
            names: ``d`` feature names, optional.
            pairs: explicit ``(n, 2)`` pairs; default all pairs, or
                ``max_pairs`` random ones drawn with ``rng``.
        """
        array = as_float_array("features", features, ndim=2, shape_hint="(n_trajectories, d)")
        check_feature_scale("features", array)
        if pairs is None:
            pair_array = trajectory_pairs(len(array), max_pairs=max_pairs, rng=rng)
        else:
            pair_array = np.asarray(pairs)
            if (
                pair_array.ndim != 2
                or pair_array.shape[1] != 2
                or not np.issubdtype(pair_array.dtype, np.integer)
            ):
                raise InputError(
                    f"`pairs` must be an integer array of shape (n_queries, 2); got "
                    f"shape {pair_array.shape} of {pair_array.dtype}."
                )
            if len(pair_array) == 0:
                raise InputError("`pairs` is empty; expected at least one pair.")
            if pair_array.min() < 0 or pair_array.max() >= len(array):
                raise InputError(
                    f"`pairs` must index trajectories 0 .. {len(array) - 1}; "
                    f"got values from {pair_array.min()} to {pair_array.max()}."
                )
        return cls(
            array,
            pair_array.astype(np.int64),
            _check_params(params, array.shape[:1]),
            _check_names(names, array.shape[-1]),
            dict(metadata or {}),
        )

    # ----- sizes ------------------------------------------------------------------------
    @property
    def n_queries(self) -> int:
        """Number of candidate queries."""
        return len(self.pairs) if self.pairs is not None else len(self.features)

    @property
    def n_options(self) -> int:
        """Options per query ``K``."""
        return 2 if self.pairs is not None else self.features.shape[1]

    @property
    def d(self) -> int:
        """Feature dimension."""
        return self.features.shape[-1]

    @property
    def trajectory_features(self) -> np.ndarray:
        """Features of every trajectory in the set, ``(n_trajectories, d)``."""
        if self.pairs is not None:
            return self.features
        return self.features.reshape(-1, self.d)

    def reference_trajectories(self, n: int, *, rng: RngLike = None) -> np.ndarray:
        """Features ``(min(n, N), d)`` of up to ``n`` distinct trajectories of the set, drawn
        with ``rng``: what a demonstration is compared with (the normalized likelihood)."""
        check_positive_int("n", n)
        trajectories = self.trajectory_features
        if n >= len(trajectories):
            return trajectories.copy()
        pick = np.sort(as_generator(rng).choice(len(trajectories), size=n, replace=False))
        return trajectories[pick]

    def __len__(self) -> int:
        return self.n_queries

    # ----- access -----------------------------------------------------------------------
    @cached_property
    def _features32(self) -> np.ndarray:
        return self.features.astype(np.float32)

    def chunk(self, start: int, stop: int, dtype: Any = np.float64) -> np.ndarray:
        """Features of queries ``start .. stop - 1``; ``(stop - start, K, d)``.

        ``dtype`` float32 reads a cached float32 copy of a trajectory set.
        """
        if self.pairs is not None:
            source = self._features32 if np.dtype(dtype) == np.float32 else self.features
            return source[self.pairs[start:stop]].astype(dtype, copy=False)
        return self.features[start:stop].astype(dtype, copy=False)

    def take(self, indices: Any) -> np.ndarray:
        """Features of the queries at ``indices``; ``(len(indices), K, d)``."""
        index = np.asarray(indices, dtype=np.int64)
        if self.pairs is not None:
            return self.features[self.pairs[index]]
        return self.features[index]

    def query(self, index: int) -> np.ndarray:
        """Features of one query, ``(K, d)``."""
        if not 0 <= index < self.n_queries:
            raise InputError(f"query index {index} out of range 0 .. {self.n_queries - 1}.")
        return self.take([index])[0]

    def options(self, index: int) -> tuple[int, ...]:
        """Trajectory indices of a query's options (into ``trajectory_features``)."""
        if self.pairs is not None:
            return tuple(int(i) for i in self.pairs[index])
        k = self.n_options
        return tuple(range(index * k, index * k + k))

    def select(
        self,
        objective: Objective,
        *,
        exclude: Sequence[int] | None = None,
        rng: RngLike = None,
        n_threads: int | None = None,
    ) -> Selection:
        """The best query of the set: :func:`dempref.core.search.select_query` on this set.

        This method is the :class:`QuerySource` protocol that the learner uses,
        so that other sources (continuous query optimization) can stand in for
        a discrete set. ``rng``: unused, the scan is deterministic (accepted for
        the protocol; the objective made its draws). ``n_threads``: threads
        scanning the set (default: the number of CPUs, at most 4).
        """
        return select_query(self, objective, exclude=exclude, n_threads=n_threads)

    def select_random(
        self,
        cost: CostFunction | None = None,
        *,
        exclude: Sequence[int] | None = None,
        rng: RngLike = None,
    ) -> Selection:
        """A query of the set drawn uniformly: :func:`dempref.core.search.select_random`."""
        return select_random(self, cost=cost, exclude=exclude, rng=rng)

    # ----- files ------------------------------------------------------------------------
    def save(self, path: str | os.PathLike, *, compress: bool = False) -> Path:
        """Write the set to an ``.npz`` file atomically (:func:`dempref.util.files.atomic_write`)
        and return its path.

        ``compress``: deflate the arrays. Random features barely compress (about
        5 % smaller) and deflating costs about 6 s per 1,000,000 trajectories, so
        the default stores them as they are; :meth:`load` reads both.
        """
        out = Path(path)
        arrays: dict[str, Any] = {
            "features" if self.pairs is not None else "queries": self.features
        }
        if self.pairs is not None:
            arrays["pairs"] = self.pairs
        if self.params is not None:
            arrays["params"] = self.params
        if self.names is not None:
            arrays["names"] = np.array(self.names)
        for key, value in self.metadata.items():
            arrays[f"meta_{key}"] = np.array(str(value))
        savez = np.savez_compressed if compress else np.savez

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as file:  # a file, so numpy adds no ".npz" to the name
                savez(file, **arrays)

        return atomic_write(out, write)

    @classmethod
    def load(
        cls, path: str | os.PathLike, *, max_pairs: int | None = DEFAULT_MAX_PAIRS, rng: RngLike = 0
    ) -> QuerySet:
        """Read a set written by :meth:`save` (or by hand), validating it.

        Raises:
            InputError: if the file is missing, not an ``.npz`` archive, has
                neither or both of ``queries`` and ``features``, or holds arrays
                of the wrong shape or with NaN or infinite values.
        """
        file = Path(path)
        if not file.is_file():
            raise InputError(f"query-set file {str(file)!r} does not exist.")
        archive = read_npz(file)
        keys = set(archive)
        has_queries, has_features = "queries" in keys, "features" in keys
        if has_queries == has_features:
            raise InputError(
                f"{str(file)!r} must hold exactly one of the arrays 'queries' "
                f"(n_queries, K, d) or 'features' (n_trajectories, d); it holds "
                f"{sorted(keys) or 'no arrays'}."
            )
        params = archive["params"] if "params" in keys else None
        names = archive["names"] if "names" in keys else None
        metadata = {k[5:]: str(archive[k]) for k in keys if k.startswith("meta_")}
        if has_queries:
            return cls.from_queries(
                archive["queries"], params=params, names=names, metadata=metadata
            )
        pairs = archive["pairs"] if "pairs" in keys else None
        return cls.from_features(
            archive["features"],
            params=params,
            names=names,
            pairs=pairs,
            max_pairs=max_pairs,
            rng=rng,
            metadata=metadata,
        )


def _check_params(params: Any, leading: tuple[int, ...]) -> np.ndarray | None:
    if params is None:
        return None
    array = as_float_array(
        "params", params, ndim=len(leading) + 1, shape_hint=f"{leading + ('n_params',)}"
    )
    if array.shape[: len(leading)] != leading:
        raise InputError(
            f"`params` must have leading shape {leading} to match the features; got {array.shape}."
        )
    return array


def _check_names(names: Any, d: int) -> tuple[str, ...] | None:
    if names is None:
        return None
    listed = tuple(str(n) for n in np.asarray(names).reshape(-1))
    if len(listed) != d:
        raise InputError(f"`names` must list d = {d} feature names; got {len(listed)}.")
    return listed
