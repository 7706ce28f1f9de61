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
dempref installed), by :func:`dempref.parallel.run_tasks`; each worker builds
the domain by name, so no simulator object crosses a process boundary. With a
``work_dir`` every finished chunk is written there atomically
(``chunk-00000.npz``, ...), and a rerun skips the chunks already there: an
interrupted run resumes where it stopped.

:func:`cached_query_set` keeps generated sets in a cache directory, one file
per ``(domain, n, seed)``, so that experiments reuse them.
"""

from __future__ import annotations

import importlib.metadata
import os
import zipfile
from collections.abc import Callable, Iterator
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dempref import files, parallel
from dempref._checks import check_choice, check_positive_int
from dempref.domains import make, names
from dempref.domains.base import Domain, feature_maps, split_key
from dempref.errors import InputError
from dempref.parallel import BACKENDS
from dempref.queries import QuerySet

FORMAT_VERSION = "1"
"""Version of the layout of generated sets and chunk files; bumped when it changes."""

DEFAULT_CHUNK_SIZE = 10_000
"""Queries per chunk. Part of a set's identity: another chunk size gives another set."""

PROGRESS_BATCH = 100
"""Queries simulated between two progress reports inside a chunk (``on_progress``)."""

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


def dempref_version() -> str:
    """The installed dempref version (``"unknown"`` when run from an uninstalled tree)."""
    try:
        return importlib.metadata.version("dempref")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


# ----- one chunk: pure ---------------------------------------------------------------------
def chunk_rng(seed: int, index: int) -> np.random.Generator:
    """The Generator of chunk ``index``: child ``index`` of ``SeedSequence(seed)``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))


def generate_chunk(
    domain: Domain,
    seed: int,
    index: int,
    count: int,
    *,
    on_progress: Callable[[int], None] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Queries of chunk ``index``: ``count`` pairs of trajectories uniform in the box.

    Args:
        domain: the domain (built in the calling process).
        seed: seed of the whole set.
        index: the chunk's index, which selects its child seed.
        count: queries in the chunk.
        on_progress: called as ``on_progress(n_done)`` with the queries of this chunk
            simulated so far, every :data:`PROGRESS_BATCH` queries (the trajectories
            are then simulated in batches of that size; each one's features are the
            same either way).

    Returns:
        ``queries`` ``(count, 2, d)`` features and ``params`` ``(count, 2, n_params)``.
    """
    p = domain.n_params
    params = domain.sample_params(N_OPTIONS * count, rng=chunk_rng(seed, index))
    if on_progress is None:
        features = domain.batch_features(params)
    else:
        step = N_OPTIONS * PROGRESS_BATCH
        parts = []
        for start in range(0, len(params), step):
            parts.append(domain.batch_features(params[start : start + step]))
            on_progress(min(start + step, len(params)) // N_OPTIONS)
        features = np.concatenate(parts)
    return features.reshape(count, N_OPTIONS, domain.d), params.reshape(count, N_OPTIONS, p)


# ----- worker processes ----------------------------------------------------------------------
_WORKER_DOMAINS: dict[str, Domain] = {}


def _chunk_task(domain_name: str, seed: int, index: int, count: int) -> tuple[Any, ...]:
    """Worker entry point: build the domain once per process, by name, then one chunk."""
    domain = _WORKER_DOMAINS.get(domain_name)
    if domain is None:
        domain = _WORKER_DOMAINS[domain_name] = make(domain_name)
    return (index, *generate_chunk(domain, seed, index, count))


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
    return _generate(domain, n, seed, jobs, backend, chunk_size, work_dir, address, on_progress)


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

        n_done, todo = 0, []
        for index in range(plan.n_chunks):
            found = None if folder is None else _read_chunk(plan, folder, index, shape)
            if found is None:
                todo.append(index)
                continue
            store(index, *found)
            n_done += plan.count(index)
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
            plan, todo, backend, jobs, address, model, within if on_progress else None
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
) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """Chunks ``(index, queries, params)`` as they finish, by :func:`dempref.parallel.run_tasks`;
    in this process when one local worker would do, reporting ``within(n_done_in_chunk)``
    as each chunk advances."""
    if backend == "local" and parallel.n_local_workers(jobs, len(todo)) <= 1:
        for index in todo:
            extra = {} if within is None else {"on_progress": within}
            yield (index, *generate_chunk(model, plan.seed, index, plan.count(index), **extra))
        return
    tasks = [(plan.domain, plan.seed, index, plan.count(index)) for index in todo]
    results = parallel.run_tasks(_chunk_task, tasks, backend=backend, jobs=jobs, address=address)
    with closing(results):
        for _, chunk in results:
            yield chunk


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
) -> QuerySet:
    """Generate ``n`` random two-option queries of ``domain``; :func:`iter_generation` drained.

    Args:
        domain, n, seed, jobs, backend, chunk_size, work_dir, address, on_progress:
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
    for these arguments), and is regenerated otherwise. Generation resumes
    from ``{file}.parts/`` if an earlier one was interrupted; the parts are
    removed once the file is written.

    Args:
        domain, n, seed, jobs: as for :func:`generate_query_set` (local backend).
        cache_dir: the cache directory; default :func:`dempref.files.cache_dir`.
        on_chunk: progress callback ``on_chunk(n_done, n)``; not called on a cache hit.
        on_progress: finer progress ``on_progress(n_done, n)`` (see
            :func:`iter_generation`); not called on a cache hit.

    Returns:
        the set, ``features`` ``(n, 2, d)`` and ``params`` ``(n, 2, n_params)``.
    """
    _check_arguments(domain, n, seed, jobs, "local", DEFAULT_CHUNK_SIZE, None)
    model = make(domain)
    try:
        path = cache_path(domain, n, seed=seed, cache_dir=cache_dir)
        if path.is_file():
            try:
                cached = QuerySet.load(path)
            except InputError:
                cached = None  # unreadable: generate it again
            if cached is not None and is_valid_set(cached, model, n, seed=seed):
                return cached
    finally:
        model.close()
    path.parent.mkdir(parents=True, exist_ok=True)
    parts = path.with_name(path.name + ".parts")
    query_set = generate_query_set(
        domain, n, seed=seed, jobs=jobs, work_dir=parts, on_chunk=on_chunk, on_progress=on_progress
    )
    save_query_set(query_set, path)
    remove_work_dir(parts)
    return query_set


def save_query_set(query_set: QuerySet, path: str | os.PathLike, *, compress: bool = False) -> Path:
    """Write ``query_set`` to ``path`` atomically, creating its folder; safe against a
    concurrent writer of the same file (each writes its own temporary file).
    ``compress``: as for :meth:`QuerySet.save`."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    return query_set.save(out, compress=compress)
