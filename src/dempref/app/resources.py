"""Shared resources of the app: domain objects, query sets built once, with their progress.

Besides the domain objects, the cache answers what a session needs to know of its
query set: its feature names and spread, and one trajectory described in words
against its trajectories.

**Query sets in stages.** A simulator domain's candidates (``Domain.speed ==
"slow"``: each rollout steps a simulator) are pairs of a trajectory set that
grows (:func:`query_stages`): first :data:`FIRST_TRAJECTORIES` random
trajectories with all their pairs (200 give 19,900 candidates, simulated in
seconds; fewer for a domain whose rollouts are slow, such as Fetch's 60), then
the full set, simulated in the background, whose first
trajectories and first pairs are those of the first stage
(:func:`dempref.queries.generation.nested_pairs`): a query or trajectory index means the
same in every stage. A session starts as soon as the first stage is ready and
its learner moves to a later stage at the next question chosen once it is
ready (:mod:`dempref.app.questions`). A configuration records its stages
(``config["stages"]``), so a session replays over the same sets whatever the
server's settings later. Vectorized domains build their one set in seconds.

:meth:`Resources.prepare` starts the build in a background thread and returns
a :class:`Preparation` whose progress is the generator's own
(:func:`dempref.queries.generation.cached_query_set` reports every 100 queries), so the
page can show a bar with an estimate; :meth:`Resources.query_set` waits for
the same build. A set found in the cache is ready at once; a set another
process is building is waited for, with that process's progress. Later stages
build at a lower priority, in their own thread, so that another robot's first
stage does not queue behind them. A build that failed says why once (the page
shows it), and is tried again on the next request after that.
"""

from __future__ import annotations

import io
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from dempref.app.errors import NotFound
from dempref.app.explain import describe
from dempref.app.facts import UPLOAD_PREFIX
from dempref.app.preparation import FIRST_TRAJECTORIES, Preparation, Stage, query_stages
from dempref.app.priority import lower_this_thread
from dempref.domains import Domain, domain_class, make, names
from dempref.domains.base import Notable
from dempref.errors import DemprefError
from dempref.queries.sets import QuerySet

LATER_STAGE_NICE = 19
"""Niceness of the child process that simulates a later stage (the lowest priority)."""


class Resources:
    """Domain objects and query sets shared by every session of the process.

    Args:
        store: the app's store (uploaded trajectory sets).
        cache_dir: where generated query sets are cached (default dempref's cache).
        build_threads: first stages built at once (later stages build one at a time,
            in a thread of their own, at a lower priority).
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
        self._later = ThreadPoolExecutor(
            1, thread_name_prefix="dempref-build-later", initializer=lower_this_thread
        )

    def close(self) -> None:
        """Stop building and release the domains."""
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._later.shutdown(wait=False, cancel_futures=True)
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
        stages = config.get("stages")
        staged = () if stages is None else tuple((s["trajectories"], s["queries"]) for s in stages)
        return (config["domain"], int(config["n_queries"]), int(config["query_seed"]), staged)

    def prepare(self, config: dict[str, Any]) -> Preparation:
        """The build of the session's query set, started now unless it runs or is done.

        A failed build is returned as it is until a caller has been given it (its
        status says why), then started again by the next call. A domain whose
        optional dependencies are missing fails at once, in this thread.
        """
        key = self.key(config)
        with self._lock:
            found = self._builds.get(key)
            if found is not None and (found.error is None or not found.reported):
                return found
            preparation = Preparation(
                config["domain"],
                int(config["stages"][0]["queries"]) if config.get("stages") else key[1],
                [Stage(s["trajectories"], s["queries"]) for s in config.get("stages") or ()],
            )
            self._builds[key] = preparation
        try:
            self._check_dependencies(config["domain"])
            self._pool.submit(self._build, config, preparation)
        except BaseException as exc:  # noqa: BLE001 - shutting down, or a missing extra
            preparation.fail(exc)
        return preparation

    @staticmethod
    def _check_dependencies(name: str) -> None:
        """Raise :class:`DependencyNotInstalled` now if the domain's extra is missing."""
        if not name.startswith(UPLOAD_PREFIX) and name in names():
            domain_class(name)

    def query_set(self, config: dict[str, Any], stage: int | None = None) -> QuerySet:
        """The session's query set (built once per process; waits for the build).

        Args:
            config: the session's configuration.
            stage: the stage to return (waits for it); default the last stage built,
                or the first once it is built.
        """
        preparation = self.prepare(config)
        if stage is None:
            stage = max(preparation.ready_stage(), 0)
        try:
            return preparation.stages[stage].future.result()
        except BaseException:
            if stage == 0:
                preparation.reported = True  # the caller was told: the next call tries again
            raise

    def ready_stage(self, config: dict[str, Any]) -> int:
        """The last stage of the session's set built in this process (-1: none yet)."""
        preparation = self.preparation(config)
        return -1 if preparation is None else preparation.ready_stage()

    def candidates(self, config: dict[str, Any], stage: int, n_queries: int) -> dict[str, Any]:
        """How many candidates a question over ``stage`` was chosen from (``n_queries``),
        and the progress of the next stage while it is being simulated (``growing``)."""
        found = {"n_queries": n_queries, "growing": False}
        preparation = self.preparation(config)
        if preparation is not None and stage + 1 < len(preparation.stages):
            later = preparation.stages[stage + 1].status()
            if not later["ready"] and not later["failed"]:
                found.update(growing=True, fraction=later["fraction"], queries=later["queries"])
        return found

    def n_stages(self, config: dict[str, Any]) -> int:
        """Stages of the session's set (1 for a set built at once)."""
        return len(config.get("stages") or ()) or 1

    def stage_of(self, config: dict[str, Any], query_set: Any) -> int:
        """The stage whose set ``query_set`` is (0 if it is none of them)."""
        preparation = self.preparation(config)
        if preparation is not None:
            for k, stage in enumerate(preparation.stages):
                future = stage.future
                if future.done() and future.exception() is None and future.result() is query_set:
                    return k
        return 0

    def trajectory_params(self, config: dict[str, Any], index: int) -> np.ndarray | None:
        """Parameters ``(n_params,)`` of trajectory ``index`` of the session's set, from
        the first stage that holds it (None if no stage does).

        Raises:
            NotFound: the set has no trajectory parameters (an uploaded set).
        """
        stages = config.get("stages") or [{"trajectories": None}]
        for k, stage in enumerate(stages):
            if stage["trajectories"] is None or index < stage["trajectories"]:
                params = self.query_set(config, k if config.get("stages") else None).params
                if params is None:
                    raise NotFound(f"trajectory {index}: this query set has no parameters.")
                flat = params.reshape(-1, params.shape[-1])
                return flat[index] if 0 <= index < len(flat) else None
        return None

    def preparation(self, config: dict[str, Any]) -> Preparation | None:
        """The build of this set, if one was started."""
        with self._lock:
            return self._builds.get(self.key(config))

    def _build(self, config: dict[str, Any], preparation: Preparation) -> None:
        stage = preparation.stages[0]
        try:
            query_set = self._make(config, 0, stage.progress)
        except BaseException as exc:  # noqa: BLE001 - handed to whoever waits for the set
            preparation.fail(exc)
            return
        preparation.finished = stage.finished = time.monotonic()
        stage.future.set_result(query_set)
        preparation.future.set_result(query_set)
        if len(preparation.stages) > 1:
            try:
                self._later.submit(self._build_later, config, preparation, 1)
            except RuntimeError:
                pass  # shutting down

    def _build_later(self, config: dict[str, Any], preparation: Preparation, index: int) -> None:
        stage = preparation.stages[index]
        stage.started = time.monotonic()
        try:
            query_set = self._make(config, index, stage.progress)
        except BaseException as exc:  # noqa: BLE001 - sessions stay on the stage before
            stage.error = (
                str(exc) if isinstance(exc, DemprefError) else f"{type(exc).__name__}: {exc}"
            )
            stage.finished = time.monotonic()
            stage.future.set_exception(exc)
            return
        stage.finished = time.monotonic()
        stage.future.set_result(query_set)
        if index + 1 < len(preparation.stages):
            self._build_later(config, preparation, index + 1)

    def _make(self, config: dict[str, Any], index: int, progress: Any) -> QuerySet:
        name = config["domain"]
        if name.startswith(UPLOAD_PREFIX):
            stored = self.store.trajectory_set(name[len(UPLOAD_PREFIX) :])
            if stored is None:
                raise NotFound(f"trajectory set {name!r} does not exist.")
            features = np.load(io.BytesIO(stored[0]), allow_pickle=False)
            return QuerySet.from_features(
                features, names=stored[1], max_pairs=config["n_queries"], rng=config["query_seed"]
            )
        from dempref.queries import generation

        stages = config.get("stages")
        if stages:
            # A later stage is simulated in a child process at the lowest priority: a long
            # Python simulation (Lunar Lander's) in this process would hold its interpreter
            # lock against the answers.
            return generation.cached_trajectory_set(
                name,
                int(stages[index]["trajectories"]),
                int(stages[index]["queries"]),
                n_first=int(stages[0]["trajectories"]),
                seed=int(config["query_seed"]),
                cache_dir=self.cache_dir,
                on_progress=progress,
                in_subprocess=index > 0,
                nice=LATER_STAGE_NICE,
            )
        return generation.cached_query_set(
            name,
            int(config["n_queries"]),
            seed=int(config["query_seed"]),
            jobs=1,
            cache_dir=self.cache_dir,
            on_progress=progress,
        )

    def feature_scale(self, config: dict[str, Any]) -> np.ndarray:
        """Spread ``(d,)`` of each feature over the first stage's trajectories (the same
        at every question of a session)."""
        key = self.key(config)
        with self._lock:
            found = self._scales.get(key)
        if found is None:
            found = self.query_set(config, 0).trajectory_features[:50_000].std(axis=0)
            with self._lock:
                self._scales[key] = found
        return found

    def feature_names(self, config: dict[str, Any]) -> list[str]:
        """Names of the session's features."""
        query_set = self.query_set(config, 0)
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


__all__ = [
    "FIRST_TRAJECTORIES",
    "UPLOAD_PREFIX",
    "Preparation",
    "Resources",
    "Stage",
    "query_stages",
]
