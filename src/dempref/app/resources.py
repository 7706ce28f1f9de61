"""Shared resources of the app: domain objects, query sets built once, with their progress.

Besides the domain objects, the cache answers what a session needs to know of its
query set: its feature names and spread, and one trajectory described in words
against its trajectories.

Building a simulator domain's query set takes a while on first use (Fetch: about
a minute for 2,000 queries here). :meth:`Resources.prepare` starts the build in
a background thread and returns a :class:`Preparation` whose progress is the
generator's own (:func:`dempref.generation.cached_query_set` reports every 100
queries), so the page can show a bar with an estimate;
:meth:`Resources.query_set` waits for the same build. A set found in the cache
is ready at once.
"""

from __future__ import annotations

import io
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dempref.app.errors import NotFound
from dempref.app.explain import describe
from dempref.app.facts import UPLOAD_PREFIX
from dempref.domains import Domain, make
from dempref.domains.base import Notable
from dempref.errors import DemprefError
from dempref.queries import QuerySet


@dataclass
class Preparation:
    """The build of one query set, as the page shows it.

    Attributes:
        domain: the domain (or ``upload:<id>``).
        n_total: queries to simulate (0 until the generator reports).
        n_done: queries simulated so far.
        started, finished: ``time.monotonic()`` of the start and the end.
        error: why the build failed, in words.
    """

    domain: str
    n_queries: int
    started: float = field(default_factory=lambda: time.monotonic())
    n_done: int = 0
    n_total: int = 0
    finished: float | None = None
    error: str | None = None
    future: Future = field(default_factory=Future, repr=False)

    def progress(self, n_done: int, n_total: int) -> None:
        self.n_done, self.n_total = n_done, n_total

    def status(self) -> dict[str, Any]:
        """``ready``, ``fraction`` (0-1), ``elapsed`` and ``eta_seconds`` (None until known)."""
        now = self.finished or time.monotonic()
        elapsed = now - self.started
        fraction = self.n_done / self.n_total if self.n_total else 0.0
        eta = None
        if self.finished is None and 0 < fraction < 1:
            eta = elapsed * (1 - fraction) / fraction
        return {
            "domain": self.domain,
            "n_queries": self.n_queries,
            "ready": self.finished is not None and self.error is None,
            "failed": self.error is not None,
            "error": self.error,
            "n_done": self.n_done,
            "n_total": self.n_total,
            "fraction": 1.0 if self.finished is not None else fraction,
            "elapsed": round(elapsed, 2),
            "eta_seconds": None if eta is None else round(eta, 1),
        }


class Resources:
    """Domain objects and query sets shared by every session of the process.

    Args:
        store: the app's store (uploaded trajectory sets).
        cache_dir: where generated query sets are cached (default dempref's cache).
        build_threads: query sets built at once.
    """

    def __init__(
        self, store: Any, *, cache_dir: str | Path | None = None, build_threads: int = 2
    ) -> None:
        self.store = store
        self.cache_dir = cache_dir
        self._lock = threading.Lock()
        self._locks: dict[str, threading.Lock] = {}
        self._domains: dict[str, Domain] = {}
        self._builds: dict[tuple, Preparation] = {}
        self._scales: dict[tuple, np.ndarray] = {}
        self._pool = ThreadPoolExecutor(build_threads, thread_name_prefix="dempref-build")

    def close(self) -> None:
        """Stop building and release the domains."""
        self._pool.shutdown(wait=False, cancel_futures=True)
        for domain in self._domains.values():
            domain.close()

    def lock(self, key: str) -> threading.Lock:
        """A lock of this process named ``key``."""
        with self._lock:
            return self._locks.setdefault(key, threading.Lock())

    # ----- domains -------------------------------------------------------------------------
    def domain(self, name: str) -> Domain:
        """The shared domain object ``name`` (rollouts under :meth:`domain_lock`);
        ``name#purpose`` is another object of the same domain, for long work."""
        with self.lock("domain/" + name):
            if name not in self._domains:
                self._domains[name] = make(name.partition("#")[0])
            return self._domains[name]

    def domain_lock(self, name: str) -> threading.Lock:
        """Serializes a domain's rollouts (simulators are not thread-safe); its renders
        need no lock (MuJoCo's run on the GL thread)."""
        return self.lock("sim/" + name)

    # ----- query sets --------------------------------------------------------------------------
    @staticmethod
    def key(config: dict[str, Any]) -> tuple:
        return (config["domain"], int(config["n_queries"]), int(config["query_seed"]))

    def prepare(self, config: dict[str, Any]) -> Preparation:
        """The build of the session's query set, started now unless it runs or is done
        (a failed build is started again)."""
        key = self.key(config)
        with self._lock:
            found = self._builds.get(key)
            if found is not None and found.error is None:
                return found
            preparation = Preparation(config["domain"], key[1])
            self._builds[key] = preparation
        try:
            self._pool.submit(self._build, config, preparation)
        except RuntimeError as exc:  # shutting down
            preparation.error = str(exc)
            preparation.finished = time.monotonic()
            preparation.future.set_exception(exc)
        return preparation

    def query_set(self, config: dict[str, Any]) -> QuerySet:
        """The session's query set (built once per process; waits for the build)."""
        return self.prepare(config).future.result()

    def preparation(self, config: dict[str, Any]) -> Preparation | None:
        """The build of this set, if one was started."""
        with self._lock:
            return self._builds.get(self.key(config))

    def _build(self, config: dict[str, Any], preparation: Preparation) -> None:
        try:
            query_set = self._make(config, preparation)
        except BaseException as exc:  # noqa: BLE001 - handed to whoever waits for the set
            preparation.error = (
                str(exc) if isinstance(exc, DemprefError) else f"{type(exc).__name__}: {exc}"
            )
            preparation.finished = time.monotonic()
            preparation.future.set_exception(exc)
            return
        preparation.finished = time.monotonic()
        preparation.future.set_result(query_set)

    def _make(self, config: dict[str, Any], preparation: Preparation) -> QuerySet:
        name = config["domain"]
        if name.startswith(UPLOAD_PREFIX):
            stored = self.store.trajectory_set(name[len(UPLOAD_PREFIX) :])
            if stored is None:
                raise NotFound(f"trajectory set {name!r} does not exist.")
            features = np.load(io.BytesIO(stored[0]), allow_pickle=False)
            return QuerySet.from_features(
                features, names=stored[1], max_pairs=config["n_queries"], rng=config["query_seed"]
            )
        from dempref.generation import cached_query_set

        return cached_query_set(
            name,
            int(config["n_queries"]),
            seed=int(config["query_seed"]),
            jobs=1,
            cache_dir=self.cache_dir,
            on_progress=preparation.progress,
        )

    def feature_scale(self, config: dict[str, Any]) -> np.ndarray:
        """Spread ``(d,)`` of each feature over the query set's trajectories."""
        key = self.key(config)
        with self._lock:
            found = self._scales.get(key)
        if found is None:
            found = self.query_set(config).trajectory_features[:50_000].std(axis=0)
            with self._lock:
                self._scales[key] = found
        return found

    def feature_names(self, config: dict[str, Any]) -> list[str]:
        """Names of the session's features."""
        query_set = self.query_set(config)
        if query_set.names is not None:
            return list(query_set.names)
        if config["domain"].startswith(UPLOAD_PREFIX):
            return [f"feature {i + 1}" for i in range(query_set.d)]
        return list(self.domain(config["domain"]).feature_names)

    def describe(
        self, config: dict[str, Any], features: Any, notable: list[Notable] | None = None
    ) -> str:
        """One trajectory ``(d,)`` in words, its events (``notable``) first, against the
        query set's trajectories."""
        reference = self.query_set(config).trajectory_features[:20_000]
        return describe(
            config["domain"], self.feature_names(config), features, reference, notable=notable
        )
