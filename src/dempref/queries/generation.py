"""Query sets at paper scale: random two-option queries of a domain, generated in chunks.

A generated set holds ``n`` queries of two trajectories each, every
trajectory's parameters uniform in the domain's box, with the features
precomputed (the paper's discretized query sets have 500,000 of them).

The work is split into chunks of a fixed ``chunk_size`` queries. Chunk ``c``
draws its parameters from ``SeedSequence(seed, spawn_key=(c,))`` (child ``c``
of ``SeedSequence(seed).spawn``), so a set depends only on ``(domain, n, seed,
chunk_size)``: never on the number of processes, the backend, or the order in
which chunks finish. With the same chunk size, a set of ``n`` queries is the
first ``n`` queries of any larger set of the same seed.

Chunks run in worker processes (``backend="local"``, started with "spawn") or
as Ray tasks (``backend="ray"``; on a cluster, every node needs the same
dempref installed), by :func:`dempref.util.parallel.run_tasks`; each worker builds
the domain by name, so no simulator object crosses a process boundary. With a
``work_dir`` every finished chunk is written there atomically
(``chunk-00000.npz``, ...), and a rerun skips the chunks already there: an
interrupted run resumes where it stopped.

:func:`cached_query_set` keeps generated sets in a cache directory, one file
per ``(domain, n, seed)``, so that experiments reuse them. A set is cut from a
larger cached set of the same seed, and a larger one starts from a smaller one
(only the queries beyond it are simulated). Processes sharing a cache never
build the same set twice at once: the first takes a lock (``{file}.lock``, an
OS file lock, released when its process ends however it ends; the file is
removed when the set is written) and writes its progress next to it
(``{file}.progress``); the others wait for the file,
reporting that progress as their own, and build it themselves only if the
first process died.
"""

from __future__ import annotations

import functools
import importlib.metadata
import json
import os
import re
import threading
import time
import zipfile
from collections.abc import Callable, Iterator
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dempref.domains import make, names
from dempref.domains.base import Domain, feature_maps, split_key
from dempref.errors import InputError
from dempref.queries.sets import QuerySet
from dempref.util import files, parallel
from dempref.util._checks import check_choice, check_positive_int
from dempref.util.parallel import BACKENDS

FORMAT_VERSION = "1"
"""Version of the layout of generated sets and chunk files; bumped when it changes."""

DEFAULT_CHUNK_SIZE = 10_000
"""Queries per chunk. Part of a set's identity: another chunk size gives another set."""

PROGRESS_BATCH = 100
"""Queries simulated between two progress reports inside a chunk (``on_progress``), on a
domain whose rollouts step a simulator (``Domain.speed == "slow"``)."""

FAST_PROGRESS_BATCH = 2500
"""The same for a vectorized domain (``Domain.speed == "fast"``): its features are computed
for a whole batch at once, and batches of 100 queries made Driver 3 times slower."""

WAIT_POLL = 0.25
"""Seconds between two looks at a set another process is building."""

N_OPTIONS = 2
"""Trajectories per generated query."""

_CHUNK_KEYS = ("queries", "params")


@dataclass(frozen=True)
class ChunkDone:
    """Progress of a generation: one chunk finished (or found finished in the work dir).

    Attributes:
        index: the chunk's index.
        n_done: queries finished so far, resumed ones included.
        n_total: queries of the whole set.
        resumed: whether the chunk was read from the work dir instead of computed.
    """

    index: int
    n_done: int
    n_total: int
    resumed: bool


@dataclass(frozen=True)
class _Plan:
    """What to generate; everything a chunk's content depends on."""

    domain: str
    n: int
    seed: int
    chunk_size: int
    version: str

    @property
    def n_chunks(self) -> int:
        return -(-self.n // self.chunk_size)

    def count(self, index: int) -> int:
        """Queries in chunk ``index`` (the last one may be short)."""
        return min(self.chunk_size, self.n - index * self.chunk_size)

    def chunk_metadata(self, index: int) -> dict[str, str]:
        return {
            "format": FORMAT_VERSION,
            "domain": self.domain,
            "seed": str(self.seed),
            "chunk_size": str(self.chunk_size),
            "version": self.version,
            "index": str(index),
            "count": str(self.count(index)),
        }

    def set_metadata(self) -> dict[str, str]:
        return {
            "format": FORMAT_VERSION,
            "domain": self.domain,
            "n": str(self.n),
            "seed": str(self.seed),
            "chunk_size": str(self.chunk_size),
            "version": self.version,
        }


@functools.cache
def dempref_version() -> str:
    """The installed dempref version (``"unknown"`` when run from an uninstalled tree); read
    once per process (reading package metadata takes milliseconds, and the app's media
    lookups ask for it)."""
    try:
        return importlib.metadata.version("dempref")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


# ----- one chunk: pure ---------------------------------------------------------------------
def chunk_rng(seed: int, index: int) -> np.random.Generator:
    """The Generator of chunk ``index``: child ``index`` of ``SeedSequence(seed)``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))


def progress_batch(domain: Domain) -> int:
    """Queries simulated between two progress reports on ``domain``
    (:data:`PROGRESS_BATCH`, or :data:`FAST_PROGRESS_BATCH` for a vectorized domain)."""
    return FAST_PROGRESS_BATCH if getattr(domain, "speed", "slow") == "fast" else PROGRESS_BATCH


def generate_chunk(
    domain: Domain,
    seed: int,
    index: int,
    count: int,
    *,
    on_progress: Callable[[int], None] | None = None,
    known: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Queries of chunk ``index``: ``count`` pairs of trajectories uniform in the box.

    Args:
        domain: the domain (built in the calling process).
        seed: seed of the whole set.
        index: the chunk's index, which selects its child seed.
        count: queries in the chunk.
        on_progress: called as ``on_progress(n_done)`` with the queries of this chunk
            simulated so far, every :func:`progress_batch` queries (the trajectories
            are then simulated in batches of that size; each one's features are the
            same either way).
        known: the chunk's first queries, ``(queries (k, 2, d), params (k, 2,
            n_params))``, from a smaller set of the same seed: they are not simulated
            again (used only if their parameters are this chunk's first ones).

    Returns:
        ``queries`` ``(count, 2, d)`` features and ``params`` ``(count, 2, n_params)``.
    """
    p = domain.n_params
    params = domain.sample_params(N_OPTIONS * count, rng=chunk_rng(seed, index))
    first = 0
    parts = []
    if known is not None:
        known_queries, known_params = known
        k = min(len(known_params), count)
        if np.array_equal(known_params[:k].reshape(-1, p), params[: N_OPTIONS * k]):
            parts.append(np.asarray(known_queries[:k]).reshape(-1, domain.d))
            first = N_OPTIONS * k
    if on_progress is None:
        parts.append(domain.batch_features(params[first:]))
    else:
        step = N_OPTIONS * progress_batch(domain)
        if first:
            on_progress(first // N_OPTIONS)
        for start in range(first, len(params), step):
            parts.append(domain.batch_features(params[start : start + step]))
            on_progress(min(start + step, len(params)) // N_OPTIONS)
    features = np.concatenate([part for part in parts if len(part)] or [np.empty((0, domain.d))])
    return features.reshape(count, N_OPTIONS, domain.d), params.reshape(count, N_OPTIONS, p)


# ----- worker processes ----------------------------------------------------------------------
_WORKER_DOMAINS: dict[str, Domain] = {}


def _chunk_task(
    domain_name: str,
    seed: int,
    index: int,
    count: int,
    known: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[Any, ...]:
    """Worker entry point: build the domain once per process, by name, then one chunk."""
    domain = _WORKER_DOMAINS.get(domain_name)
    if domain is None:
        domain = _WORKER_DOMAINS[domain_name] = make(domain_name)
    return (index, *generate_chunk(domain, seed, index, count, known=known))


# ----- chunk files -----------------------------------------------------------------------------
def chunk_path(work_dir: Path, index: int) -> Path:
    """File of chunk ``index`` in ``work_dir``."""
    return Path(work_dir) / f"chunk-{index:05d}.npz"


def _write_chunk(
    plan: _Plan, work_dir: Path, index: int, queries: np.ndarray, params: np.ndarray
) -> None:
    arrays = {f"meta_{k}": np.array(v) for k, v in plan.chunk_metadata(index).items()}

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as file:
            np.savez(file, queries=queries, params=params, **arrays)

    # Again, in case a concurrent run of the same set finished and removed it.
    work_dir.mkdir(parents=True, exist_ok=True)
    files.atomic_write(chunk_path(work_dir, index), write)


def _read_chunk(
    plan: _Plan, work_dir: Path, index: int, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray] | None:
    """The chunk's arrays if its file exists and belongs to ``plan``, else ``None``."""
    path = chunk_path(work_dir, index)
    if not path.is_file():
        return None
    count = plan.count(index)
    try:
        with np.load(path, allow_pickle=False) as archive:
            expected = plan.chunk_metadata(index)
            if any(str(archive.get(f"meta_{k}", "")) != v for k, v in expected.items()):
                return None
            queries, params = (archive[k] for k in _CHUNK_KEYS)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None  # unreadable (e.g. written by hand): compute it again
    d, p = shape
    if queries.shape != (count, N_OPTIONS, d) or params.shape != (count, N_OPTIONS, p):
        return None
    if not (np.all(np.isfinite(queries)) and np.all(np.isfinite(params))):
        return None
    return queries, params


def remove_work_dir(work_dir: str | os.PathLike) -> None:
    """Delete the chunk files of ``work_dir`` (and temporary files left by killed runs),
    then the directory itself if nothing else is in it."""
    folder = Path(work_dir)
    if not folder.is_dir():
        return
    for path in folder.glob("chunk-*.npz"):
        path.unlink(missing_ok=True)
    for path in folder.glob(".chunk-*.tmp*"):
        if not files.writer_alive(path):  # another run may be writing it right now
            path.unlink(missing_ok=True)
    try:
        folder.rmdir()
    except OSError:
        pass  # the user keeps other files there, or another run is writing


# ----- generation ------------------------------------------------------------------------------
def _check_arguments(
    domain: str,
    n: int,
    seed: int,
    jobs: int | None,
    backend: str,
    chunk_size: int,
    address: str | None,
) -> None:
    name, features = split_key(domain)  # a key such as "driver@paper" names a feature map
    if name not in names() or features not in feature_maps(name):
        raise InputError(f"unknown domain {domain!r}; expected one of {', '.join(names())}.")
    check_positive_int("n", n)
    check_positive_int("seed", seed, minimum=0)
    if jobs is not None:
        check_positive_int("jobs", jobs)
    check_positive_int("chunk_size", chunk_size)
    check_choice("backend", backend, BACKENDS)
    if address is not None and backend != "ray":
        raise InputError(
            f"`address` ({address!r}) names a Ray cluster and needs backend='ray'; "
            f"got backend={backend!r}."
        )


def iter_generation(
    domain: str,
    n: int,
    *,
    seed: int = 0,
    jobs: int | None = None,
    backend: str = "local",
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    work_dir: str | os.PathLike | None = None,
    address: str | None = None,
    on_progress: Callable[[int, int], None] | None = None,
    prefix: tuple[np.ndarray, np.ndarray] | None = None,
) -> Iterator[ChunkDone | QuerySet]:
    """Generate a query set: an iterator of a :class:`ChunkDone` per chunk, then the set.

    Chunks found in ``work_dir`` (written by an earlier, interrupted run with
    the same domain, seed, chunk size and dempref version) are yielded first
    with ``resumed=True``; the others are computed, written to ``work_dir``
    and yielded as they finish. Closing the iterator early stops the workers;
    the chunks written so far stay for the next run. The arguments are checked
    when this is called, before anything runs.

    Args:
        domain: a registered domain name (:func:`dempref.domains.names`), or a key
            naming a feature map too, such as ``"driver@paper"`` (its own cache file).
        n: number of queries.
        seed: non-negative seed of the set.
        jobs: worker processes (local) or concurrent Ray tasks; default all CPUs
            (local) or as many as the Ray cluster runs.
        backend: ``"local"`` (a process pool) or ``"ray"``.
        chunk_size: queries per chunk; part of the set's identity.
        work_dir: directory for the chunk files, so that a run can resume; none
            by default (nothing is written).
        address: address of a running Ray cluster (``backend="ray"`` only);
            default: start a local Ray instance with ``jobs`` CPUs, or use the
            one this process is already connected to.
        on_progress: called as ``on_progress(n_done, n)`` while chunks computed in
            this process advance (every :data:`PROGRESS_BATCH` queries; with worker
            processes or Ray, once per chunk), for a progress bar within a chunk.
        prefix: ``(queries (k, 2, d), params (k, 2, n_params))``, the first ``k``
            queries of this set (a smaller set of the same domain, seed and chunk
            size): they are taken instead of simulated (chunks they cover whole are
            yielded with ``resumed=True``).

    Returns:
        an iterator of :class:`ChunkDone`, one per chunk, then the
        :class:`QuerySet`: ``features`` ``(n, 2, d)``,
        ``params`` ``(n, 2, n_params)``, ``names`` the domain's feature names and
        ``metadata`` ``format``, ``domain``, ``n``, ``seed``, ``chunk_size`` and
        ``version`` (of dempref).

    Raises:
        InputError: unknown domain, ``n < 1``, ``jobs < 1``, a negative seed,
            an unknown backend, or ``address`` without the Ray backend.
        DependencyNotInstalled: ``backend="ray"`` without Ray installed.
    """
    # Checked here, when called, not when first iterated: a bad argument fails
    # before a caller draws a progress bar or starts anything.
    _check_arguments(domain, n, seed, jobs, backend, chunk_size, address)
    if backend == "ray":
        parallel.import_ray()
    return _generate(
        domain, n, seed, jobs, backend, chunk_size, work_dir, address, on_progress, prefix
    )


def _generate(
    domain: str,
    n: int,
    seed: int,
    jobs: int | None,
    backend: str,
    chunk_size: int,
    work_dir: str | os.PathLike | None,
    address: str | None,
    on_progress: Callable[[int, int], None] | None = None,
    prefix: tuple[np.ndarray, np.ndarray] | None = None,
) -> Iterator[ChunkDone | QuerySet]:
    model = make(domain)
    try:
        plan = _Plan(domain, n, seed, chunk_size, dempref_version())
        shape = (model.d, model.n_params)
        queries = np.empty((n, N_OPTIONS, model.d))
        params = np.empty((n, N_OPTIONS, model.n_params))
        folder = None if work_dir is None else Path(work_dir)
        if folder is not None:
            folder.mkdir(parents=True, exist_ok=True)

        stored = np.zeros(plan.n_chunks, dtype=bool)

        def store(index: int, chunk_queries: np.ndarray, chunk_params: np.ndarray) -> None:
            start = index * chunk_size
            queries[start : start + len(chunk_queries)] = chunk_queries
            params[start : start + len(chunk_params)] = chunk_params
            stored[index] = True

        n_known = 0 if prefix is None else min(len(prefix[0]), n)
        known: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        n_done, todo = 0, []
        for index in range(plan.n_chunks):
            found = None if folder is None else _read_chunk(plan, folder, index, shape)
            start, count = index * chunk_size, plan.count(index)
            if found is None and prefix is not None and start < n_known:
                part = (prefix[0][start : start + count], prefix[1][start : start + count])
                if len(part[0]) == count and _is_chunk_start(model, plan, index, part[1]):
                    found = part
                else:
                    known[index] = part  # its first queries; the rest is simulated
            if found is None:
                todo.append(index)
                continue
            store(index, *found)
            n_done += count
            yield ChunkDone(index, n_done, n, resumed=True)

        reported, done_before = n_done, n_done

        def report(done: int) -> None:  # each count once, chunk ends included
            nonlocal reported
            if on_progress is not None and done > reported:
                reported = done
                on_progress(done, n)

        def within(k: int) -> None:
            report(done_before + k)

        results = _chunks(
            plan, todo, backend, jobs, address, model, within if on_progress else None, known
        )
        # closing() stops the workers at once if we stop early (an error, or
        # the caller closing this generator), instead of whenever it is collected.
        with closing(results):
            for index, chunk_queries, chunk_params in results:
                if folder is not None:
                    _write_chunk(plan, folder, index, chunk_queries, chunk_params)
                store(index, chunk_queries, chunk_params)
                n_done += plan.count(index)
                report(n_done)
                done_before = n_done
                yield ChunkDone(index, n_done, n, resumed=False)

        if not np.all(stored):  # a bug, not a user error: never hand out unfilled memory
            missing = np.flatnonzero(~stored)
            raise RuntimeError(f"chunks {missing.tolist()[:10]} of {plan.n_chunks} never arrived")
        yield QuerySet.from_queries(
            queries, params=params, names=model.feature_names, metadata=plan.set_metadata()
        )
    finally:
        model.close()


def _chunks(
    plan: _Plan,
    todo: list[int],
    backend: str,
    jobs: int | None,
    address: str | None,
    model: Domain,
    within: Callable[[int], None] | None = None,
    known: dict[int, tuple[np.ndarray, np.ndarray]] | None = None,
) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """Chunks ``(index, queries, params)`` as they finish, by
    :func:`dempref.util.parallel.run_tasks`;
    in this process when one local worker would do, reporting ``within(n_done_in_chunk)``
    as each chunk advances. ``known``: the first queries of some chunks, not simulated."""
    known = known or {}
    if backend == "local" and parallel.n_local_workers(jobs, len(todo)) <= 1:
        for index in todo:
            extra: dict[str, Any] = {"known": known.get(index)}
            if within is not None:
                extra["on_progress"] = within
            yield (index, *generate_chunk(model, plan.seed, index, plan.count(index), **extra))
        return
    tasks = [(plan.domain, plan.seed, index, plan.count(index), known.get(index)) for index in todo]
    results = parallel.run_tasks(_chunk_task, tasks, backend=backend, jobs=jobs, address=address)
    with closing(results):
        for _, chunk in results:
            yield chunk


def _is_chunk_start(model: Domain, plan: _Plan, index: int, params: np.ndarray) -> bool:
    """Whether ``params`` ``(k, 2, n_params)`` are the first ``k`` queries' parameters of
    chunk ``index`` of ``plan`` (drawing them costs nothing next to simulating them)."""
    drawn = model.sample_params(N_OPTIONS * len(params), rng=chunk_rng(plan.seed, index))
    return np.array_equal(drawn, np.asarray(params).reshape(-1, model.n_params))


def generate_query_set(
    domain: str,
    n: int,
    *,
    seed: int = 0,
    jobs: int | None = None,
    backend: str = "local",
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    work_dir: str | os.PathLike | None = None,
    on_chunk: Callable[[int, int], None] | None = None,
    address: str | None = None,
    on_progress: Callable[[int, int], None] | None = None,
    prefix: tuple[np.ndarray, np.ndarray] | None = None,
) -> QuerySet:
    """Generate ``n`` random two-option queries of ``domain``; :func:`iter_generation` drained.

    Args:
        domain, n, seed, jobs, backend, chunk_size, work_dir, address, on_progress, prefix:
            as for :func:`iter_generation`.
        on_chunk: called as ``on_chunk(n_done, n)`` after every chunk
            (queries done so far, resumed ones included, and the total).

    Returns:
        the set, ``features`` ``(n, 2, d)`` and ``params`` ``(n, 2, n_params)``;
        identical for any ``jobs`` and ``backend``.
    """
    for item in iter_generation(
        domain,
        n,
        seed=seed,
        jobs=jobs,
        backend=backend,
        chunk_size=chunk_size,
        work_dir=work_dir,
        address=address,
        on_progress=on_progress,
        prefix=prefix,
    ):
        if isinstance(item, QuerySet):
            return item
        if on_chunk is not None:
            on_chunk(item.n_done, item.n_total)
    raise AssertionError("iter_generation ended without a query set")  # unreachable


# ----- cache -----------------------------------------------------------------------------------
def cache_path(
    domain: str, n: int, *, seed: int = 0, cache_dir: str | os.PathLike | None = None
) -> Path:
    """The cache file of a set: ``{cache_dir}/query-sets/{domain}-n{n}-seed{seed}.npz``."""
    root = Path(cache_dir) if cache_dir is not None else files.cache_dir()
    return root / "query-sets" / f"{domain}-n{n}-seed{seed}.npz"


def is_valid_set(query_set: QuerySet, domain: Domain, n: int, *, seed: int) -> bool:
    """Whether ``query_set`` is the generated set of ``(domain, n, seed)`` by this dempref.

    Checks the metadata (format, domain, n, seed, default chunk size, dempref
    version), the shapes ``(n, 2, d)`` and ``(n, 2, n_params)`` and the names.
    """
    expected = _Plan(domain.key, n, seed, DEFAULT_CHUNK_SIZE, dempref_version()).set_metadata()
    return (
        query_set.pairs is None
        and all(query_set.metadata.get(k) == v for k, v in expected.items())
        and query_set.features.shape == (n, N_OPTIONS, domain.d)
        and query_set.params is not None
        and query_set.params.shape == (n, N_OPTIONS, domain.n_params)
        and query_set.names == tuple(domain.feature_names)
    )


def cached_query_set(
    domain: str,
    n: int,
    *,
    seed: int = 0,
    jobs: int | None = None,
    cache_dir: str | os.PathLike | None = None,
    on_chunk: Callable[[int, int], None] | None = None,
    on_progress: Callable[[int, int], None] | None = None,
) -> QuerySet:
    """The generated set of ``(domain, n, seed)``, from the cache or generated and cached.

    The file is :func:`cache_path`; a cached file is used only if
    :func:`is_valid_set` accepts it (it was written by this dempref version
    for these arguments), and is regenerated otherwise. A valid cached set of
    the same domain and seed with more queries gives this one by its first
    ``n`` queries (nothing is simulated); one with fewer gives its first
    queries (only the rest is simulated). Generation resumes from
    ``{file}.parts/`` if an earlier one was interrupted; the parts are removed
    once the file is written.

    Another process building the same file meanwhile is waited for (see the
    module docstring): its progress is reported to ``on_progress``, and the
    file it writes is returned.

    Args:
        domain, n, seed, jobs: as for :func:`generate_query_set` (local backend).
        cache_dir: the cache directory; default :func:`dempref.util.files.cache_dir`.
        on_chunk: progress callback ``on_chunk(n_done, n)``; not called on a cache hit.
        on_progress: finer progress ``on_progress(n_done, n)`` (see
            :func:`iter_generation`); not called on a cache hit.

    Returns:
        the set, ``features`` ``(n, 2, d)`` and ``params`` ``(n, 2, n_params)``.
    """
    _check_arguments(domain, n, seed, jobs, "local", DEFAULT_CHUNK_SIZE, None)
    path = cache_path(domain, n, seed=seed, cache_dir=cache_dir)
    model = make(domain)
    try:
        found = _load_valid(path, model, n, seed)
        if found is not None:
            return found
        path.parent.mkdir(parents=True, exist_ok=True)
        with _SetLock(path, on_progress):
            found = _load_valid(path, model, n, seed)  # written while we waited
            if found is not None:
                return found
            larger, smaller = _cached_neighbours(path, model, n, seed)
            if larger is not None:  # the first n queries of a larger set are this set
                query_set = QuerySet.from_queries(
                    larger.features[:n],
                    params=larger.params[:n],
                    names=larger.names,
                    metadata=_Plan(
                        domain, n, seed, DEFAULT_CHUNK_SIZE, dempref_version()
                    ).set_metadata(),
                )
                save_query_set(query_set, path)
                return query_set
            prefix = None if smaller is None else (smaller.features, smaller.params)
            del smaller
            parts = path.with_name(path.name + ".parts")
            progress_file = _progress_path(path)

            def report(done: int, total: int) -> None:
                _write_progress(progress_file, done, total)
                if on_progress is not None:
                    on_progress(done, total)

            try:
                query_set = generate_query_set(
                    domain,
                    n,
                    seed=seed,
                    jobs=jobs,
                    work_dir=parts,
                    on_chunk=on_chunk,
                    on_progress=report,
                    prefix=prefix,
                )
                save_query_set(query_set, path)
            finally:
                progress_file.unlink(missing_ok=True)
            remove_work_dir(parts)
            return query_set
    finally:
        model.close()


def _load_valid(path: Path, model: Domain, n: int, seed: int) -> QuerySet | None:
    """The set in ``path`` if it is the generated set of ``(model, n, seed)``, else None."""
    if not path.is_file():
        return None
    try:
        cached = QuerySet.load(path)
    except InputError:
        return None  # unreadable: generate it again
    return cached if is_valid_set(cached, model, n, seed=seed) else None


def _cached_neighbours(
    path: Path, model: Domain, n: int, seed: int
) -> tuple[QuerySet | None, QuerySet | None]:
    """The smallest valid cached set of the same domain and seed with more than ``n``
    queries, else the largest with fewer (``(larger, None)``, ``(None, smaller)``, or
    ``(None, None)``)."""
    pattern = re.compile(rf"^{re.escape(model.name)}-n(\d+)-seed{seed}\.npz$")
    sizes = []
    for file in path.parent.glob(f"{model.name}-n*-seed{seed}.npz"):
        match = pattern.match(file.name)
        if match is not None and int(match.group(1)) != n:
            sizes.append(int(match.group(1)))
    larger = sorted(size for size in sizes if size > n)
    smaller = sorted((size for size in sizes if size < n), reverse=True)
    for size in larger:
        other = cache_path(model.name, size, seed=seed, cache_dir=path.parents[1])
        found = _load_valid(other, model, size, seed)
        if found is not None:
            return found, None
    for size in smaller:
        other = cache_path(model.name, size, seed=seed, cache_dir=path.parents[1])
        found = _load_valid(other, model, size, seed)
        if found is not None:
            return None, found
    return None, None


def _progress_path(path: Path) -> Path:
    return path.with_name(path.name + ".progress")


def _write_progress(progress_file: Path, done: int, total: int) -> None:
    text = json.dumps({"n_done": int(done), "n_total": int(total), "pid": os.getpid()})
    try:
        files.atomic_write_text(progress_file, text)
    except OSError:
        pass  # progress is a courtesy to waiting processes; the build goes on


def _read_progress(progress_file: Path) -> tuple[int, int] | None:
    try:
        data = json.loads(progress_file.read_text())
        return int(data["n_done"]), int(data["n_total"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


class _SetLock:
    """An exclusive OS lock on ``{file}.lock`` for building one cached set.

    Entering waits for the lock, reporting the holder's progress file to
    ``on_progress`` meanwhile; the lock is released on exit, or by the OS when
    the process ends. Without ``fcntl`` (not POSIX) nothing is locked.
    """

    def __init__(self, path: Path, on_progress: Callable[[int, int], None] | None) -> None:
        self.path = path.with_name(path.name + ".lock")
        self.progress_file = _progress_path(path)
        self.on_progress = on_progress
        self._file: Any = None

    def __enter__(self) -> _SetLock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return self
        last = None
        while True:
            handle = open(self.path, "a+b")  # noqa: SIM115 - held until __exit__
            try:
                fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.close()
                seen = _read_progress(self.progress_file)
                if seen is not None and seen != last and self.on_progress is not None:
                    last = seen
                    self.on_progress(*seen)
                time.sleep(WAIT_POLL)
                continue
            except BaseException:
                handle.close()
                raise
            # The holder removes the file before it lets go: a lock taken on a removed
            # file is no lock, so look again.
            try:
                same = os.stat(self.path).st_ino == os.fstat(handle.fileno()).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self._file = handle
                return self
            handle.close()

    def __exit__(self, *exc: object) -> None:
        if self._file is not None:
            self.path.unlink(missing_ok=True)  # while locked: see __enter__
            self._file.close()  # releases the lock
            self._file = None


def _exit_with_parent(poll: float = 1.0) -> None:
    """End this (child) process when its parent is gone, however the parent died (a killed
    server must not leave its set builder running at the lowest priority for minutes)."""
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll)
        os._exit(1)

    threading.Thread(target=watch, name="dempref-parent-watch", daemon=True).start()


def cache_in_subprocess(
    domain: str,
    n: int,
    *,
    seed: int = 0,
    cache_dir: str | os.PathLike | None = None,
    on_progress: Callable[[int, int], None] | None = None,
    nice: int = 0,
) -> None:
    """Build the cached set of ``(domain, n, seed)`` in a child process (spawned), at
    ``nice`` more than this process where the system allows, reporting its progress.

    The child runs :func:`cached_query_set`: it takes the set's lock and writes its
    progress file, which this process reads every :data:`WAIT_POLL` seconds for
    ``on_progress``. A long build thus holds neither this process's interpreter lock
    nor its cores' share (the app builds a robot's full set this way while people
    answer). Returns when the file is written.

    Raises:
        RuntimeError: the child failed (its exit code says how).
    """
    from multiprocessing import get_context

    _check_arguments(domain, n, seed, 1, "local", DEFAULT_CHUNK_SIZE, None)
    path = cache_path(domain, n, seed=seed, cache_dir=cache_dir)
    child = get_context("spawn").Process(
        target=_cache_child,
        args=(domain, n, seed, None if cache_dir is None else str(cache_dir), nice),
        daemon=True,
    )
    child.start()
    progress_file, last = _progress_path(path), None
    try:
        while child.is_alive():
            seen = _read_progress(progress_file)
            if seen is not None and seen != last and on_progress is not None:
                last = seen
                on_progress(*seen)
            child.join(WAIT_POLL)
    finally:
        if child.is_alive():  # this process is stopping: do not leave the child behind
            child.terminate()
            child.join(5)
    if child.exitcode != 0:
        raise RuntimeError(
            f"building the {domain} set of {n} queries in a child process failed "
            f"(exit code {child.exitcode})."
        )
    if on_progress is not None and last != (n, n):
        on_progress(n, n)


def _cache_child(domain: str, n: int, seed: int, cache_dir: str | None, nice: int) -> None:
    _exit_with_parent()
    if nice and hasattr(os, "nice"):
        try:
            os.nice(nice)
        except OSError:
            pass  # not permitted: build at the parent's priority
    cached_query_set(domain, n, seed=seed, jobs=1, cache_dir=cache_dir)


# ----- trajectory sets built in stages ----------------------------------------------------------
def colex_pairs(k: Any) -> np.ndarray:
    """Pairs ``(i, j)``, ``i < j``, at positions ``k`` of the colexicographic order
    ``(0, 1), (0, 2), (1, 2), (0, 3), ...`` (``k = j (j - 1) / 2 + i``): the pairs of the
    first ``m`` trajectories are its first ``m (m - 1) / 2``, whatever ``m``.

    Args:
        k: non-negative integer positions, any shape.

    Returns:
        ``k.shape + (2,)`` int64.
    """
    k = np.asarray(k, dtype=np.int64)
    j = np.floor((1 + np.sqrt(1 + 8 * k.astype(np.float64))) / 2).astype(np.int64)
    j = np.where(j * (j - 1) // 2 > k, j - 1, j)  # float rounding, either way
    j = np.where((j + 1) * j // 2 <= k, j + 1, j)
    return np.stack([k - j * (j - 1) // 2, j], axis=-1)


def nested_pairs(n_first: int, n_trajectories: int, n_pairs: int, *, seed: int) -> np.ndarray:
    """The candidate pairs of a trajectory set that grows from ``n_first`` trajectories.

    All ``n_first (n_first - 1) / 2`` pairs of the first ``n_first`` trajectories
    first (colexicographic order, :func:`colex_pairs`), then ``n_pairs`` minus those
    distinct pairs drawn uniformly among the pairs that involve a later trajectory,
    in colexicographic order. So the set of the first ``n_first`` trajectories is a
    prefix of the grown one: a query or trajectory index means the same in both.

    Args:
        n_first: trajectories of the first set (all its pairs are kept).
        n_trajectories: trajectories of the grown set, at least ``n_first``.
        n_pairs: pairs of the grown set, from ``C(n_first, 2)`` to ``C(n_trajectories, 2)``.
        seed: seed of the draw (with the sizes: the same arguments, the same pairs).

    Returns:
        ``(n_pairs, 2)`` int64 trajectory indices, ``i < j``.
    """
    first = n_first * (n_first - 1) // 2
    total = n_trajectories * (n_trajectories - 1) // 2
    if not (2 <= n_first <= n_trajectories and first <= n_pairs <= total):
        raise InputError(
            f"`n_pairs` must lie between C(n_first, 2) = {first} and C(n_trajectories, 2) = "
            f"{total} with 2 <= n_first <= n_trajectories; got n_first={n_first}, "
            f"n_trajectories={n_trajectories}, n_pairs={n_pairs}."
        )
    extra = n_pairs - first
    rng = np.random.default_rng([seed, n_first, n_trajectories, n_pairs])
    if extra == total - first:
        chosen = np.arange(first, total, dtype=np.int64)
    else:
        chosen = np.unique(rng.integers(first, total, size=extra))
        while len(chosen) < extra:
            more = rng.integers(first, total, size=extra - len(chosen))
            chosen = np.unique(np.concatenate([chosen, more]))
    return colex_pairs(np.concatenate([np.arange(first, dtype=np.int64), chosen]))


def cached_trajectory_set(
    domain: str,
    n_trajectories: int,
    n_pairs: int,
    *,
    n_first: int,
    seed: int = 0,
    cache_dir: str | os.PathLike | None = None,
    on_progress: Callable[[int, int], None] | None = None,
    in_subprocess: bool = False,
    nice: int = 0,
) -> QuerySet:
    """A trajectory set of ``domain`` whose candidates are pairs (:func:`nested_pairs`).

    Its trajectories are the first ``n_trajectories`` of the generated set of
    ``ceil(n_trajectories / 2)`` queries of ``seed`` (:func:`cached_query_set`, so
    cached and shared between processes as that set is): a set with more
    trajectories simulates only the ones beyond, and its first ``n_first``
    trajectories with all their pairs are the set of ``n_first`` trajectories.

    Args:
        domain: a registered domain.
        n_trajectories, n_pairs, n_first: sizes, as for :func:`nested_pairs`.
        seed: seed of the trajectories and of the pairs.
        cache_dir: the cache directory; default :func:`dempref.util.files.cache_dir`.
        on_progress: ``on_progress(n_done, n_trajectories)`` in trajectories simulated
            (not called when the trajectories are cached).
        in_subprocess: simulate missing trajectories in a child process
            (:func:`cache_in_subprocess`, ``nice`` more than this one).

    Returns:
        a :class:`~dempref.queries.sets.QuerySet` of ``features`` ``(n_trajectories, d)``,
        ``params`` ``(n_trajectories, n_params)`` and ``pairs`` ``(n_pairs, 2)``.
    """
    check_positive_int("n_trajectories", n_trajectories, minimum=2)
    pairs = nested_pairs(n_first, n_trajectories, n_pairs, seed=seed)
    n_queries = -(-n_trajectories // N_OPTIONS)

    def progress(done: int, total: int) -> None:
        if on_progress is not None:
            on_progress(min(N_OPTIONS * done, n_trajectories), n_trajectories)

    if in_subprocess:
        model = make(domain)
        try:
            target = cache_path(domain, n_queries, seed=seed, cache_dir=cache_dir)
            cached = _load_valid(target, model, n_queries, seed)
        finally:
            model.close()
        if cached is None:
            cache_in_subprocess(
                domain, n_queries, seed=seed, cache_dir=cache_dir, on_progress=progress, nice=nice
            )
    queries = cached_query_set(
        domain, n_queries, seed=seed, jobs=1, cache_dir=cache_dir, on_progress=progress
    )
    d, p = queries.d, queries.params.shape[-1]
    return QuerySet.from_features(
        queries.features.reshape(-1, d)[:n_trajectories],
        params=queries.params.reshape(-1, p)[:n_trajectories],
        names=queries.names,
        pairs=pairs,
        metadata={
            **queries.metadata,
            "n": str(n_pairs),
            "trajectories": str(n_trajectories),
            "first": str(n_first),
        },
    )


def save_query_set(query_set: QuerySet, path: str | os.PathLike, *, compress: bool = False) -> Path:
    """Write ``query_set`` to ``path`` atomically, creating its folder; safe against a
    concurrent writer of the same file (each writes its own temporary file).
    ``compress``: as for :meth:`QuerySet.save`."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    return query_set.save(out, compress=compress)
