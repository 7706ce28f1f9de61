"""Session logic of the app, between the HTTP routes (or the terminal) and the learner.

A session is a stored configuration plus an event log (demonstrations, then
answers). Its :class:`~dempref.learner.Learner` lives in memory and is rebuilt
from the log after a restart. Every operation that draws random numbers gets
its own generator seeded from ``(seed, step)``, so replaying the log gives the
identical belief, and the pending query is stored, so the same question is
served after a restart.

Every demonstration and answer is committed to the store *before* the
operation returns; the next query is then computed right away, so it is
ready when the person asks for it. Answers come first: work done ahead of
time (pre-rendering the options) waits while an answer, a query or a
demonstration is in flight, on a thread of the lowest priority
(:mod:`dempref.app.priority`).

Other processes may serve the same database. Before an operation decides
anything, it compares the session's stored version with the one in memory
and replays the events it missed (:meth:`SessionManager._refresh`), so every
process decides from the committed log, exactly as one server would.
"""

from __future__ import annotations

import functools
import hashlib
import hmac
import secrets
import sqlite3
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dempref._checks import check_positive_int
from dempref.acquisition import ACQUISITIONS
from dempref.app import media
from dempref.app.explain import describe, explain
from dempref.app.priority import Priority, lower_this_thread
from dempref.app.store import Store
from dempref.belief import DEMO_LIKELIHOODS, SamplerSettings
from dempref.choice import ABOUT_EQUAL, CHOICE_MODELS, make_choice_model
from dempref.domains import Domain, make, names
from dempref.errors import DemprefError, InputError
from dempref.learner import Learner
from dempref.queries import QuerySet
from dempref.stopping import COSTS, make_cost

UPLOAD_PREFIX = "upload:"
"""Sessions on an uploaded trajectory set name their domain ``upload:<set id>``."""

TELEOP_DOMAINS = ("driver",)
"""Domains the browser can teleoperate live (it replicates their dynamics)."""

SERVER_TELEOP_DOMAINS = ("lunar_lander", "fetch")
"""Domains teleoperated live with the server stepping the simulator (:mod:`dempref.app.teleop`)."""

PRERENDER_PATIENCE = 5.0
"""Seconds a pre-render waits for no answer to be in flight before it renders anyway."""

FAST_DOMAINS = ("driver", "lds")
"""Domains whose features are vectorized: large query sets are generated in seconds.
Simulator domains (MuJoCo, Box2D) get at most ``sim_queries`` candidates."""


class AppError(DemprefError):
    """An error with an HTTP status, raised by the session logic."""

    status = 400

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class BadRequest(AppError, ValueError):
    """The request is well-formed but its values are not acceptable (400)."""


class NotFound(AppError):
    """No such session, study, participant or media (404)."""

    status = 404


class Forbidden(AppError):
    """The token is missing or belongs to someone else (403)."""

    status = 403


class Conflict(AppError):
    """The request does not fit the session's state: stale query, already answered (409)."""

    status = 409


def new_token() -> str:
    """An unguessable token (256 bits)."""
    return secrets.token_urlsafe(32)


def token_hash(token: str) -> str:
    """What the store keeps of a token."""
    return hashlib.sha256(token.encode()).hexdigest()


def check_token(token: str | None, stored_hash: str) -> None:
    """Raise :class:`Forbidden` unless ``token`` hashes to ``stored_hash``."""
    if not token or not hmac.compare_digest(token_hash(token), stored_hash):
        raise Forbidden("this session needs its own token: `Authorization: Bearer <token>`.")


def default_config() -> dict[str, Any]:
    """Defaults of a session's configuration."""
    return {
        "domain": "driver",
        "query_type": "weak",
        "acquisition": "information",
        "cost": 0.0,
        "cost_kind": "constant",
        "max_queries": 20,
        "demo_likelihood": "normalized",
        "beta_demo": None,
        "n_samples": 100,
    }


def build_query_set(
    domain: str, n: int, *, seed: int = 0, cache_dir: str | Path | None = None
) -> QuerySet:
    """The candidate queries of a domain: ``n`` random two-option queries with ``params``.

    Uses :func:`dempref.generation.cached_query_set` (cached on disk).
    """
    from dempref.generation import cached_query_set

    return cached_query_set(domain, n, seed=seed, jobs=1, cache_dir=cache_dir)


@dataclass
class Live:
    """A session in memory: its learner and a lock serializing its operations."""

    id: str
    config: dict[str, Any]
    learner: Learner
    n_demonstrations: int = 0
    n_answers: int = 0
    n_events: int = 0
    version: int = -1  # never a stored version: the first refresh replays the whole log
    done_reason: str | None = None
    first_value: float | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)


def _foreground(method: Callable) -> Callable:
    """Run a method as foreground work of :attr:`SessionManager.priority` (someone waits)."""

    @functools.wraps(method)
    def wrapped(self: SessionManager, *args: Any, **kwargs: Any) -> Any:
        with self.priority.foreground():
            return method(self, *args, **kwargs)

    return wrapped


class SessionManager:
    """Creates, rebuilds and advances sessions.

    Args:
        store: the database.
        n_queries: size of a domain's generated query set for new sessions.
        query_seed: seed of the generated query sets.
        cache_dir: where generated query sets are cached (default dempref's cache).
        prerender: render the options' animations in a background thread as
            soon as a query is chosen.
        domains: the domains new sessions may use (default all registered).
        sim_queries: at most this many candidates for simulator domains (not
            in :data:`FAST_DOMAINS`), whose rollouts are slow.
        selection_threads: threads one query selection may use (the learners'
            ``n_threads``); default the number of CPUs, at most 4.
    """

    def __init__(
        self,
        store: Store,
        *,
        n_queries: int = 100_000,
        query_seed: int = 0,
        cache_dir: str | Path | None = None,
        prerender: bool = True,
        domains: tuple[str, ...] | None = None,
        sim_queries: int = 2000,
        selection_threads: int | None = None,
    ) -> None:
        self.store = store
        self.selection_threads = (
            None
            if selection_threads is None
            else check_positive_int("selection_threads", selection_threads)
        )
        self.n_queries = n_queries
        self.sim_queries = sim_queries
        self.query_seed = query_seed
        self.cache_dir = cache_dir
        self.domains = tuple(domains or (n for n in names() if not n.endswith("_test")))
        self._live: dict[str, Live] = {}
        self._live_lock = threading.Lock()
        self._build_locks: dict[str, threading.Lock] = {}
        self._query_sets: dict[tuple, QuerySet] = {}
        self._scales: dict[tuple, np.ndarray] = {}
        self._domain_objects: dict[str, Domain] = {}
        self._domain_locks: dict[str, threading.Lock] = {}
        self._cache_lock = threading.Lock()
        # Answers first (dempref.app.priority): a pre-render waits while an answer, a query
        # or a demonstration is in flight, and runs on a thread of the lowest priority.
        self.priority = Priority()
        self._render_pool = (
            ThreadPoolExecutor(max_workers=1, initializer=lower_this_thread) if prerender else None
        )
        self._render_backlog = 0

    def close(self) -> None:
        """Stop the background renderer and release the domains."""
        if self._render_pool is not None:
            self._render_pool.shutdown(wait=False, cancel_futures=True)
        for domain in self._domain_objects.values():
            domain.close()

    # ----- shared resources ------------------------------------------------------------------
    def _lock_for(self, table: dict[str, threading.Lock], key: str) -> threading.Lock:
        with self._cache_lock:
            return table.setdefault(key, threading.Lock())

    def domain(self, name: str) -> Domain:
        """The shared domain object ``name`` (use with :meth:`domain_lock`)."""
        with self._lock_for(self._domain_locks, name):
            if name not in self._domain_objects:
                self._domain_objects[name] = make(name)
            return self._domain_objects[name]

    def domain_lock(self, name: str) -> threading.Lock:
        """Serializes rollouts and renders of a domain (simulators are not thread-safe)."""
        return self._lock_for(self._domain_locks, name + "/sim")

    def query_set(self, config: dict[str, Any]) -> QuerySet:
        """The session's query set (built once per process)."""
        key = (config["domain"], config["n_queries"], config["query_seed"])
        with self._lock_for(self._build_locks, repr(key)):
            if key not in self._query_sets:
                self._query_sets[key] = self._build(config)
            return self._query_sets[key]

    def _build(self, config: dict[str, Any]) -> QuerySet:
        name = config["domain"]
        if name.startswith(UPLOAD_PREFIX):
            stored = self.store.trajectory_set(name[len(UPLOAD_PREFIX) :])
            if stored is None:
                raise NotFound(f"trajectory set {name!r} does not exist.")
            import io

            features = np.load(io.BytesIO(stored[0]), allow_pickle=False)
            return QuerySet.from_features(
                features,
                names=stored[1],
                max_pairs=config["n_queries"],
                rng=config["query_seed"],
            )
        return build_query_set(
            name, config["n_queries"], seed=config["query_seed"], cache_dir=self.cache_dir
        )

    def feature_names(self, config: dict[str, Any]) -> list[str]:
        """Names of the session's features."""
        query_set = self.query_set(config)
        if query_set.names is not None:
            return list(query_set.names)
        if config["domain"].startswith(UPLOAD_PREFIX):
            return [f"feature {i + 1}" for i in range(query_set.d)]
        return list(self.domain(config["domain"]).feature_names)

    def feature_scale(self, config: dict[str, Any]) -> np.ndarray:
        """Spread ``(d,)`` of each feature over the query set's trajectories."""
        key = (config["domain"], config["n_queries"], config["query_seed"])
        if key not in self._scales:
            features = self.query_set(config).trajectory_features[:50_000]
            self._scales[key] = features.std(axis=0)
        return self._scales[key]

    # ----- creation ---------------------------------------------------------------------------
    def check_config(self, request: dict[str, Any]) -> dict[str, Any]:
        """A complete, validated configuration from a (partial) request."""
        config = default_config()
        config.update({k: v for k, v in request.items() if v is not None})
        domain = config["domain"]
        if domain.startswith(UPLOAD_PREFIX):
            if self.store.trajectory_set(domain[len(UPLOAD_PREFIX) :]) is None:
                raise BadRequest(f"`domain` {domain!r}: no such uploaded trajectory set.")
        elif domain not in self.domains:
            raise BadRequest(
                f"`domain` must be one of {', '.join(self.domains)} or 'upload:<set id>'; "
                f"got {domain!r}."
            )
        for key, table in (
            ("query_type", CHOICE_MODELS),
            ("acquisition", ACQUISITIONS),
            ("cost_kind", COSTS),
            ("demo_likelihood", DEMO_LIKELIHOODS),
        ):
            if config[key] not in table:
                raise BadRequest(
                    f"`{key}` must be one of {', '.join(sorted(table))}; got {config[key]!r}."
                )
        fast = domain in FAST_DOMAINS or domain.startswith(UPLOAD_PREFIX)
        config.setdefault(
            "n_queries", self.n_queries if fast else min(self.n_queries, self.sim_queries)
        )
        config.setdefault("query_seed", self.query_seed)
        config.setdefault("seed", secrets.randbelow(2**31))
        return config

    def create(
        self,
        request: dict[str, Any],
        *,
        study_id: str | None = None,
        participant_id: str | None = None,
        token: str | None = None,
    ) -> tuple[str, str]:
        """Create a session; returns ``(id, token)``."""
        config = self.check_config(request)
        self.query_set(config)  # fail now, not at the first question, if it cannot be built
        session_id = secrets.token_hex(8)
        token = token or new_token()
        self.store.create_session(
            session_id,
            token_hash(token),
            config,
            study_id=study_id,
            participant_id=participant_id,
        )
        return session_id, token

    def authenticate(self, session_id: str, token: str | None) -> None:
        """Raise :class:`NotFound` or :class:`Forbidden` unless ``token`` opens the session."""
        row = self.store.session(session_id)
        if row is None:
            raise NotFound(f"session {session_id!r} does not exist.")
        check_token(token, row.token_hash)
        if row.study_id is not None:  # the study's endpoints enforce the survey and the blinding
            raise Forbidden(
                f"session {session_id!r} is part of a study; it is answered only through "
                "/api/participants/{id}/query and /answers."
            )

    # ----- the learner -----------------------------------------------------------------------
    def _new_learner(self, config: dict[str, Any]) -> Learner:
        return Learner(
            self.query_set(config),
            make_choice_model(config["query_type"]),
            acquisition=config["acquisition"],
            cost=make_cost(config["cost_kind"], float(config["cost"])),
            # A person's demonstration is compared with the trajectories of the session's
            # query set. Sessions stored before the choice existed replay with the paper's form.
            demo_likelihood=config.get("demo_likelihood", "paper"),
            beta_demo=None if config["beta_demo"] is None else float(config["beta_demo"]),
            sampler=SamplerSettings(n_samples=int(config["n_samples"]), n_chains=25),
            exclude_asked=True,
            n_threads=self.selection_threads,
            rng=np.random.default_rng([config["seed"], 0]),
        )

    @staticmethod
    def _seed_step(live: Live, step: int, purpose: int = 0) -> None:
        """Give the learner the generator of one step, so a replay draws the same numbers."""
        live.learner.rng = np.random.default_rng([live.config["seed"], step, purpose])

    def live(self, session_id: str) -> Live:
        """The in-memory session, rebuilt from the store if needed and brought up to the
        committed log (which another process may have moved)."""
        with self._live_lock:
            live = self._live.get(session_id)
        if live is None:
            live = self._build_live(session_id)
        with live.lock:
            self._refresh(live)
        return live

    def _build_live(self, session_id: str) -> Live:
        with self._lock_for(self._build_locks, "session/" + session_id):
            with self._live_lock:
                if session_id in self._live:
                    return self._live[session_id]
            row = self.store.session(session_id)
            if row is None:
                raise NotFound(f"session {session_id!r} does not exist.")
            live = Live(session_id, row.config, self._new_learner(row.config))
            self._refresh(live)
            with self._live_lock:
                self._live[session_id] = live
            return live

    def _refresh(self, live: Live) -> None:
        """Replay the events committed since ``live`` last looked (hold ``live.lock``).

        The version is read before the events: an event committed in between is
        replayed now and the next look finds nothing more to replay.
        """
        version, done_reason = self.store.version(live.id)
        if version == live.version:
            return
        for event in self.store.events(live.id, after=live.n_events):
            self._apply(live, event.seq, event.kind, event.payload)
        live.done_reason = done_reason
        live.version = version

    def forget(self, session_id: str) -> None:
        """Drop the in-memory session (it is rebuilt from the store on next use)."""
        with self._live_lock:
            self._live.pop(session_id, None)

    def _apply(self, live: Live, seq: int, kind: str, payload: dict[str, Any]) -> None:
        self._seed_step(live, seq)
        if kind == "demonstration":
            live.learner.add_demonstrations(np.asarray(payload["features"])[None, :])
            live.n_demonstrations += 1
        else:
            live.learner.update(int(payload["index"]), int(payload["answer"]))
            live.n_answers += 1
            if live.first_value is None:
                live.first_value = float(payload["value"])
        live.n_events = seq

    # ----- state --------------------------------------------------------------------------------
    def state(self, session_id: str) -> dict[str, Any]:
        """The session's state: counts, current estimate, ``done``."""
        live = self.live(session_id)
        samples = live.learner.samples
        return {
            "id": session_id,
            "config": {k: v for k, v in live.config.items() if k != "seed"},
            "feature_names": self.feature_names(live.config),
            "teleoperation": live.config["domain"] in TELEOP_DOMAINS + SERVER_TELEOP_DOMAINS,
            "teleop_mode": (
                "browser"
                if live.config["domain"] in TELEOP_DOMAINS
                else "server"
                if live.config["domain"] in SERVER_TELEOP_DOMAINS
                else None
            ),
            "n_demonstrations": live.n_demonstrations,
            "n_answers": live.n_answers,
            "estimate": samples.mean_direction().tolist(),
            "uncertainty": samples.weights.std(axis=0).tolist(),
            "done": live.done_reason is not None,
            "reason": live.done_reason,
        }

    # ----- demonstrations ---------------------------------------------------------------------
    @_foreground
    def add_demonstration(
        self,
        session_id: str,
        *,
        params: Any = None,
        controls: Any = None,
        trajectory: int | None = None,
    ) -> dict[str, Any]:
        """Condition on one demonstration (given by params, per-step controls or a trajectory
        of the query set), committed before returning."""
        live = self.live(session_id)
        given = [x is not None for x in (params, controls, trajectory)]
        if sum(given) != 1:
            raise BadRequest("give exactly one of `params`, `controls` or `trajectory`.")
        with live.lock:
            self._refresh(live)
            if live.done_reason is not None:
                raise Conflict("the session is finished; it takes no more demonstrations.")
            if live.n_answers:
                raise Conflict(
                    "demonstrations come before the questions (Theorem 2 of the DemPref paper);"
                    " this session has already answered questions."
                )
            payload = self._demonstration(live.config, params, controls, trajectory)
            seq = live.n_events + 1
            try:
                self.store.append_event(session_id, "demonstration", payload, expect_seq=seq)
            except sqlite3.IntegrityError:
                self._refresh(live)
                raise Conflict(
                    "the session changed meanwhile (another window or server); reload it."
                ) from None
            self._apply(live, seq, "demonstration", payload)
        return {
            "n_demonstrations": live.n_demonstrations,
            "features": payload["features"],
            "key": f"d{live.n_demonstrations}",
            "description": describe(
                live.config["domain"], self.feature_names(live.config), payload["features"]
            ),
        }

    def _demonstration(
        self, config: dict[str, Any], params: Any, controls: Any, trajectory: int | None
    ) -> dict[str, Any]:
        query_set = self.query_set(config)
        if trajectory is not None:
            n = len(query_set.trajectory_features)
            if not 0 <= trajectory < n:
                raise BadRequest(f"`trajectory` must be in 0 .. {n - 1}; got {trajectory}.")
            features = query_set.trajectory_features[trajectory]
            return {"source": "trajectory", "trajectory": trajectory, "features": features.tolist()}
        if config["domain"].startswith(UPLOAD_PREFIX):
            raise BadRequest("an uploaded trajectory set takes demonstrations as `trajectory`.")
        domain = self.domain(config["domain"])
        with self.domain_lock(config["domain"]):
            if params is not None:
                checked = domain.check_params(params)[0]
                features = domain.features(checked)
                payload = {"source": "params", "params": checked.tolist()}
            else:
                checked = domain.check_controls(controls, allow_short=True)
                if len(checked) < domain.horizon:  # an episode cut short coasts: zero controls
                    pad = np.zeros((domain.horizon - len(checked), domain.n_control))
                    checked = np.concatenate(
                        [checked, np.clip(pad, domain.control_low, domain.control_high)]
                    )
                features = domain.trajectory_features(domain.rollout_controls(checked))
                payload = {"source": "controls", "controls": checked.tolist()}
        if not np.all(np.isfinite(features)):
            raise BadRequest("this demonstration has non-finite features; try another.")
        payload["features"] = np.asarray(features, dtype=float).tolist()
        return payload

    # ----- queries ------------------------------------------------------------------------------
    def query_ready(self, session_id: str) -> bool:
        """Whether :meth:`query` is cheap now: the session is in memory and its open
        question is chosen (or it is finished)."""
        with self._live_lock:
            live = self._live.get(session_id)
        if live is None:
            return False
        if live.done_reason is not None:
            return True
        pending = self.store.pending(session_id)
        return pending is not None and pending.get("seq") == live.n_events

    @_foreground
    def query(self, session_id: str) -> dict[str, Any]:
        """The pending query (chosen now if there is none), or ``{"done": True, "reason"}``."""
        live = self.live(session_id)
        with live.lock:
            self._refresh(live)
            if live.done_reason is None:
                pending = self.store.pending(session_id)
                if pending is None or pending.get("seq") != live.n_events:
                    pending = self._choose(live)
                if pending is not None and pending.get("shown_at") is None:
                    pending["shown_at"] = time.time()
                    stored = {k: v for k, v in pending.items() if k not in ("query_id", "created")}
                    self.store.update_pending(session_id, pending["query_id"], stored)
            if live.done_reason is not None:
                return {"done": True, "reason": live.done_reason, "n_answers": live.n_answers}
        return self._describe_query(live, pending)

    def _choose(self, live: Live) -> dict[str, Any] | None:
        """Select the next query and store it as pending, or finish the session."""
        reason = None
        if live.n_answers >= int(live.config["max_queries"]):
            reason = "budget"
        else:
            self._seed_step(live, live.n_events, 1)
            try:
                selection = live.learner.select()
            except InputError:
                selection, reason = None, "exhausted"
            if selection is not None and live.learner.should_stop(selection):
                reason = "stopping_rule"
        if reason is not None:
            self.store.set_done(live.id, reason)
            self._refresh(live)  # the first reason stored stays, from whichever process
            return None
        options = list(live.learner.query_set.options(selection.index))
        pending = {
            "seq": live.n_events,
            "number": live.n_answers + 1,
            "index": selection.index,
            "options": options,
            "value": selection.value,
            "cost": selection.cost,
            "objective": selection.objective,
            "shown_at": None,
        }
        query_id = f"q{live.n_events + 1}-{selection.index}"
        self.store.set_pending(live.id, query_id, pending)
        # Serve what is stored: the first query chosen for this position, by any process.
        stored = self.store.pending(live.id)
        if stored is not None and stored.get("seq") == live.n_events:
            pending = stored
        else:  # the session moved on meanwhile; the caller refreshes and asks again
            pending["query_id"], pending["created"] = query_id, time.time()
        for option in pending["options"]:
            self._prerender(live.id, live.config, f"t{option}")
        return pending

    def _describe_query(self, live: Live, pending: dict[str, Any]) -> dict[str, Any]:
        config = live.config
        features = live.learner.query_set.query(pending["index"])
        names = self.feature_names(config)
        base = f"/api/sessions/{live.id}/media"
        return {
            "done": False,
            "query_id": pending["query_id"],
            "number": pending["number"],
            "options": [
                {
                    "label": label,
                    "trajectory": option,
                    "media_url": f"{base}/t{option}/animation.gif",
                    "player_url": f"{base}/t{option}",
                    "features": dict(zip(names, f.tolist(), strict=True)),
                }
                for label, option, f in zip("AB", pending["options"], features, strict=True)
            ],
            "answers": [0, 1, "about_equal"] if config["query_type"] == "weak" else [0, 1],
            "explanation": explain(config["domain"], names, features, self.feature_scale(config)),
            "progress": {
                "number": pending["number"],
                "max_queries": int(config["max_queries"]),
                "acquisition": config["acquisition"],
                "value": pending["value"],
                "cost": pending["cost"],
                "objective": pending["objective"],
                "first_value": live.first_value
                if live.first_value is not None
                else pending["value"],
                "stops_by_itself": bool(
                    ACQUISITIONS[config["acquisition"]].supports_stopping and config["cost"] > 0
                ),
            },
        }

    # ----- answers -----------------------------------------------------------------------------
    @_foreground
    def answer(
        self,
        session_id: str,
        query_id: str,
        answer: int | str,
        *,
        extra: Callable[[dict[str, Any]], list[tuple[str, tuple]]] | None = None,
    ) -> dict[str, Any]:
        """Record an answer (committed), update the belief and choose the next query.

        Args:
            session_id: the session.
            query_id: the pending query's id.
            answer: ``0`` (A), ``1`` (B) or ``"about_equal"`` (weak queries).
            extra: statements to commit in the same transaction (a study's survey).
        """
        live = self.live(session_id)
        with live.lock:
            self._refresh(live)
            if live.done_reason is not None:
                raise Conflict(f"the session is finished ({live.done_reason}); no query is open.")
            pending = self.store.pending(session_id)
            if pending is None or pending.get("seq") != live.n_events:
                pending = self._choose(live)
            answered = {e.query_id for e in self.store.events(session_id) if e.query_id}
            if query_id in answered:
                raise Conflict(f"query {query_id!r} was already answered; nothing changed.")
            if pending is None or pending["query_id"] != query_id:
                current = pending["query_id"] if pending else None
                raise Conflict(
                    f"query {query_id!r} is not the open question (that is {current!r}); "
                    "GET the query again."
                )
            code = self._answer_code(live.config, answer)
            now = time.time()
            shown = pending.get("shown_at") or pending["created"]
            payload = {
                "number": pending["number"],
                "index": pending["index"],
                "options": pending["options"],
                "answer": code,
                "value": pending["value"],
                "cost": pending["cost"],
                "objective": pending["objective"],
                "shown_at": shown,
                "answered_at": now,
                "seconds_to_answer": now - shown,
            }
            seq = live.n_events + 1
            statements = extra(payload) if extra is not None else None
            try:
                self.store.append_event(
                    session_id,
                    "answer",
                    payload,
                    query_id=query_id,
                    expect_seq=seq,
                    extra=statements,
                )
            except sqlite3.IntegrityError:  # another request (or process) wrote first
                self._refresh(live)
                if live.done_reason is not None:
                    raise Conflict(
                        f"the session is finished ({live.done_reason}); nothing changed."
                    ) from None
                raise Conflict(
                    f"query {query_id!r} was already answered; nothing changed."
                ) from None
            self._apply(live, seq, "answer", payload)
            self._choose(live)
        return {"n_answers": live.n_answers, "done": live.done_reason is not None}

    @staticmethod
    def _answer_code(config: dict[str, Any], answer: int | str) -> int:
        if answer in (0, 1) and not isinstance(answer, bool):
            return int(answer)
        if answer == "about_equal":
            if config["query_type"] != "weak":
                raise BadRequest("'about_equal' is only an answer to weak queries.")
            return ABOUT_EQUAL
        raise BadRequest(f"`answer` must be 0 (A), 1 (B) or 'about_equal'; got {answer!r}.")

    def stop(self, session_id: str) -> dict[str, Any]:
        """The person stops: the session is finished."""
        live = self.live(session_id)
        with live.lock:
            self._refresh(live)
            if live.done_reason is None:
                self.store.set_done(session_id, "user")
                self._refresh(live)
        return self.state(session_id)

    # ----- gallery, result ----------------------------------------------------------------------
    def gallery(self, session_id: str, n: int = 6) -> dict[str, Any]:
        """``n`` random trajectories of the query set to pick a demonstration from."""
        live = self.live(session_id)
        features = live.learner.query_set.trajectory_features
        rng = np.random.default_rng([live.config["seed"], 1_000_000 + live.n_demonstrations])
        picks = rng.choice(len(features), size=min(n, len(features)), replace=False)
        names = self.feature_names(live.config)
        return {
            "trajectories": [
                {
                    "trajectory": int(i),
                    "player_url": f"/api/sessions/{session_id}/media/t{int(i)}",
                    "media_url": f"/api/sessions/{session_id}/media/t{int(i)}/animation.gif",
                    "features": dict(zip(names, features[i].tolist(), strict=True)),
                    "description": describe(live.config["domain"], names, features[i]),
                }
                for i in picks
            ]
        }

    def result(self, session_id: str) -> dict[str, Any]:
        """The learned weights with their spread, and the trajectory the robot now chooses."""
        live = self.live(session_id)
        samples = live.learner.samples
        estimate = samples.mean_direction()
        names = self.feature_names(live.config)
        choice = self.robot_choice(live)
        return {
            "feature_names": names,
            "estimate": estimate.tolist(),
            "mean": samples.weights.mean(axis=0).tolist(),
            "std": samples.weights.std(axis=0).tolist(),
            "quantiles": {
                q: np.quantile(samples.weights, float(q), axis=0).tolist()
                for q in ("0.05", "0.25", "0.5", "0.75", "0.95")
            },
            "samples": samples.weights.tolist(),
            "robot_choice": {
                "source": choice["source"],
                "features": dict(zip(names, choice["features"], strict=True)),
                "player_url": f"/api/sessions/{session_id}/media/{choice['key']}",
                "media_url": f"/api/sessions/{session_id}/media/{choice['key']}/animation.gif",
                "description": describe(live.config["domain"], names, choice["features"]),
            },
            "plot_url": f"/api/sessions/{session_id}/result/weights.png",
            "n_answers": live.n_answers,
            "n_demonstrations": live.n_demonstrations,
            "done": live.done_reason is not None,
            "reason": live.done_reason,
        }

    def robot_choice(self, live: Live) -> dict[str, Any]:
        """The trajectory best under the current estimate: optimized over the domain's
        controls when :mod:`dempref.trajopt` applies, else the best of the query set
        (cached in the store per number of events)."""
        key = f"r{live.n_events}"
        cached = self.store.media(live.id, key, "choice")
        if cached is not None:
            return cached[1]
        estimate = live.learner.samples.mean_direction()
        query_set = live.learner.query_set
        best = int(np.argmax(query_set.trajectory_features @ estimate))
        choice = {
            "source": "best of the query set",
            "key": f"t{best}",
            "features": query_set.trajectory_features[best].tolist(),
        }
        if not live.config["domain"].startswith(UPLOAD_PREFIX):
            from dempref.trajopt import optimize_trajectory

            domain = self.domain(live.config["domain"])
            with self.domain_lock(live.config["domain"]):
                optimized = optimize_trajectory(
                    domain,
                    estimate,
                    n_restarts=2,
                    max_evaluations=4000,
                    rng=np.random.default_rng([live.config["seed"], live.n_events, 2]),
                )
            if float(optimized.features @ estimate) > float(np.dot(choice["features"], estimate)):
                choice = {
                    "source": "optimized under the learned reward",
                    "key": key,
                    "params": np.asarray(optimized.params).tolist(),
                    "features": np.asarray(optimized.features).tolist(),
                }
        self.store.put_media(live.id, key, "choice", b"", choice)
        return choice

    def weights_plot(self, session_id: str) -> bytes:
        """PNG of the belief over the weights (stored per number of events)."""
        from dempref.app.plots import weights_png

        live = self.live(session_id)
        key = f"p{live.n_events}"
        stored = self.store.media(session_id, key, "png")
        if stored is not None:
            return stored[0]
        data = weights_png(live.learner.samples.weights, self.feature_names(live.config))
        self.store.put_media(session_id, key, "png", data, {})
        return data

    # ----- media ------------------------------------------------------------------------------
    def _trajectory(self, session_id: str, config: dict[str, Any], key: str) -> Any:
        """The rollout named by a media key: ``t<i>`` (query set), ``d<k>`` (demonstration),
        ``r<n>`` (robot's choice)."""
        domain = self.domain(config["domain"])
        kind, number = key[0], int(key[1:])
        if kind == "t":
            params = self.query_set(config).params
            if params is None:
                raise NotFound(f"media {key!r}: this query set has no trajectory parameters.")
            flat = params.reshape(-1, params.shape[-1])
            if not 0 <= number < len(flat):
                raise NotFound(f"media {key!r} does not exist.")
            return domain.rollout(flat[number])
        if kind == "d":
            demos = [e for e in self.store.events(session_id) if e.kind == "demonstration"]
            if not 1 <= number <= len(demos):
                raise NotFound(f"media {key!r} does not exist.")
            payload = demos[number - 1].payload
            if payload["source"] == "params":
                return domain.rollout(np.asarray(payload["params"]))
            if payload["source"] == "controls":
                return domain.rollout_controls(np.asarray(payload["controls"]))
            return self._trajectory(session_id, config, f"t{payload['trajectory']}")
        choice = self.store.media(session_id, key, "choice")
        if choice is None or "params" not in choice[1]:
            raise NotFound(f"media {key!r} does not exist.")
        return domain.rollout(np.asarray(choice[1]["params"]))

    def _frames(self, session_id: str, config: dict[str, Any], key: str) -> tuple[list, float]:
        if config["domain"].startswith(UPLOAD_PREFIX):
            raise NotFound(f"media {key!r} of an uploaded set are stored as uploaded.")
        domain = self.domain(config["domain"])
        with self.domain_lock(config["domain"]):
            trajectory = self._trajectory(session_id, config, key)
            try:
                frames = domain.render(trajectory)
            except NotImplementedError:
                raise NotFound(
                    f"domain {config['domain']!r} cannot draw its trajectories."
                ) from None
        # Renderers may draw fewer frames than states (tosser): keep the real duration.
        return media.subsample(frames, (len(trajectory.states) - 1) * domain.dt)

    def media(self, session_id: str, key: str, kind: str) -> tuple[bytes, dict[str, Any]]:
        """Media ``kind`` (``strip``, ``gif``, ``mp4``) of ``key``, rendered once and stored."""
        config = self.store.session(session_id).config
        if config["domain"].startswith(UPLOAD_PREFIX) and key.startswith("t"):
            return self._uploaded_media(config, key, kind, session_id)
        if config["domain"].startswith(UPLOAD_PREFIX) and key.startswith("d"):
            demos = [e for e in self.store.events(session_id) if e.kind == "demonstration"]
            number = int(key[1:])
            if not 1 <= number <= len(demos):
                raise NotFound(f"media {key!r} does not exist.")
            key = f"t{demos[number - 1].payload['trajectory']}"
            return self._uploaded_media(config, key, kind, session_id)
        stored = self.store.media(session_id, key, kind)
        if stored is not None:
            return stored
        frames, fps = self._frames(session_id, config, key)
        if kind == "strip":
            data, meta = media.strip(frames, fps)
        elif kind == "gif":
            data, meta = media.gif(frames, fps), {"fps": fps}
        else:
            data, meta = media.mp4(frames, fps), {"fps": fps}
        self.store.put_media(session_id, key, kind, data, meta)
        return data, meta

    def player(self, session_id: str, key: str) -> dict[str, Any]:
        """What the browser's player needs to show ``key``.

        Driver trajectories are drawn by the browser itself from the states
        (``kind: "states"``: no rendering, instant); others from a rendered
        frame strip (``kind: "strip"``).
        """
        config = self.store.session(session_id).config
        if config["domain"] in TELEOP_DOMAINS:
            domain = self.domain(config["domain"])
            with self.domain_lock(config["domain"]):
                trajectory = self._trajectory(session_id, config, key)
            return {
                "kind": "states",
                "domain": config["domain"],
                "states": np.asarray(trajectory.states).tolist(),
                "other_states": np.asarray(trajectory.extra["other_states"]).tolist(),
                "n_frames": len(trajectory.states),
                "fps": 1.0 / domain.dt,
                "frame_width": 280,
                "frame_height": 350,
            }
        _, meta = self.media(session_id, key, "strip")
        return {"kind": "strip", **meta}

    def _uploaded_media(
        self, config: dict[str, Any], key: str, kind: str, session_id: str
    ) -> tuple[bytes, dict[str, Any]]:
        set_id = config["domain"][len(UPLOAD_PREFIX) :]
        stored_kind = "strip" if kind == "strip" else "original"
        stored = self.store.trajectory_media(set_id, int(key[1:]), stored_kind)
        if stored is None:
            raise NotFound(f"media {key!r} does not exist.")
        return stored

    def _prerender(self, session_id: str, config: dict[str, Any], key: str) -> None:
        """Render a strip in the background, unless a backlog says the machine is busy."""
        if config["domain"].startswith(UPLOAD_PREFIX) or config["domain"] in TELEOP_DOMAINS:
            return  # uploads are stored rendered; the browser draws Driver itself
        with self._cache_lock:
            if self._render_pool is None or self._render_backlog > 4:
                return
            self._render_backlog += 1

        def work() -> None:
            try:
                self.priority.wait_quiet(timeout=PRERENDER_PATIENCE)
                self.media(session_id, key, "strip")
            except (DemprefError, NotImplementedError, sqlite3.Error):
                pass  # rendered again, with the error shown, when the browser asks for it
            finally:
                with self._cache_lock:
                    self._render_backlog -= 1

        self._render_pool.submit(work)

    # ----- export --------------------------------------------------------------------------
    def export(self, session_id: str) -> dict[str, Any]:
        """Everything of a session: configuration, demonstrations, queries with answers and
        timings, and the belief samples."""
        live = self.live(session_id)
        row = self.store.session(session_id)
        names = self.feature_names(live.config)
        query_set = live.learner.query_set
        demonstrations, queries = [], []
        for event in self.store.events(session_id):
            if event.kind == "demonstration":
                demonstrations.append({"seq": event.seq, "created": event.created, **event.payload})
            else:
                payload = dict(event.payload)
                code = payload["answer"]
                payload["answer_label"] = "about_equal" if code == ABOUT_EQUAL else "AB"[code]
                payload["features"] = query_set.query(payload["index"]).tolist()
                queries.append({"seq": event.seq, "query_id": event.query_id, **payload})
        return {
            "session": {
                "id": session_id,
                "created": row.created,
                "config": live.config,
                "done": live.done_reason is not None,
                "reason": live.done_reason,
            },
            "feature_names": names,
            "demonstrations": demonstrations,
            "queries": queries,
            "estimate": live.learner.samples.mean_direction().tolist(),
            "belief_samples": live.learner.samples.weights.tolist(),
        }
