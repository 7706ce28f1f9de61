"""Session logic of the app, between the HTTP routes (or the terminal) and the learner.

A session is a stored configuration plus an event log (demonstrations, then
answers). Its :class:`~dempref.learner.Learner` lives in memory and is rebuilt
from the log after a restart. Every operation that draws random numbers gets
its own generator seeded from ``(seed, step)``, so replaying the log gives the
identical belief, and the pending query is stored, so the same question is
served after a restart.

Every demonstration and answer is committed to the store *before* the
operation returns; the next query is then computed right away, so it is
ready when the person asks for it. While the person watches a question, the
next question for each possible answer is computed and rendered ahead of time
(:mod:`dempref.app.speculation`); the answer adopts its outcome, which is
exactly what computing it then would give. Answers come first: that work
waits while an answer, a query or a demonstration is in flight
(:mod:`dempref.app.priority`).

Other processes may serve the same database. Before an operation decides
anything, it compares the session's stored version with the one in memory
and replays the events it missed (:meth:`SessionManager._refresh`), so every
process decides from the committed log, exactly as one server would.

The manager's rooms: :class:`~dempref.app.resources.Resources` (domains and
query sets, built once with progress), :class:`~dempref.app.players.Players`
(animations), :class:`~dempref.app.speculation.Speculator` (work ahead of
time).
"""

from __future__ import annotations

import copy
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
from dempref.app.errors import AppError, BadRequest, Conflict, Forbidden, NotFound
from dempref.app.explain import describe, explain
from dempref.app.players import Players
from dempref.app.priority import Priority
from dempref.app.resources import UPLOAD_PREFIX, Preparation, Resources
from dempref.app.speculation import Outcome, Round, Speculator
from dempref.app.store import Store
from dempref.belief import DEMO_LIKELIHOODS, SamplerSettings
from dempref.choice import ABOUT_EQUAL, CHOICE_MODELS, make_choice_model
from dempref.domains import Domain, names
from dempref.errors import InputError
from dempref.learner import Learner
from dempref.queries import QuerySet
from dempref.search import Selection
from dempref.stopping import COSTS, make_cost

__all__ = [
    "UPLOAD_PREFIX",
    "AppError",
    "BadRequest",
    "Conflict",
    "Forbidden",
    "NotFound",
    "SessionManager",
]

TELEOP_DOMAINS = ("driver",)
"""Domains the browser can teleoperate live (it replicates their dynamics)."""

SERVER_TELEOP_DOMAINS = ("lunar_lander", "fetch")
"""Domains teleoperated live with the server stepping the simulator (:mod:`dempref.app.teleop`)."""

FAST_DOMAINS = ("driver", "lds")
"""Domains whose features are vectorized: large query sets are generated in seconds.
Simulator domains (MuJoCo, Box2D) get at most ``sim_queries`` candidates."""

DEFAULT_COST = {
    # epsilon (bits) of the query-independent cost tuned by `dempref experiment
    # stopping-constant --beta 1 --domains lds,driver,lunar_lander,tosser,fetch` (the app's
    # choice model has beta = 1; 16 tuning users, 30 weak queries, 20,000-query sets;
    # docs/results/stopping-constant-beta1/report.md): the mean over the tuning users of
    # the paper's rule. Re-running the experiment updates these numbers and nothing else.
    "lds": 0.2636,
    "driver": 0.1832,
    "tosser": 0.0941,
    "fetch": 0.1568,
    "lunar_lander": 0.2140,
}
"""Default cost of a question per domain (constant cost; other sets: no cost)."""

OPTIMIZE_EVALUATIONS = {True: 4000, False: 600}
"""Rollouts of the robot's choice on the result page, by ``Domain.smooth``: the
simulator domains are 10-100 times slower per rollout (Fetch: 600 take about 6 s)."""


def new_token() -> str:
    """An unguessable token (256 bits)."""
    return secrets.token_urlsafe(32)


def token_hash(token: str) -> str:
    """What the store keeps of a token."""
    return hashlib.sha256(token.encode()).hexdigest()


def check_token(token: str | None, stored_hash: str) -> None:
    """Raise :class:`Forbidden` unless ``token`` hashes to ``stored_hash``."""
    if not token or not hmac.compare_digest(token_hash(token), stored_hash):
        raise Forbidden(
            "this session belongs to the browser that started it: open its resume link "
            "(offered on the session's pages) to continue it here."
        )


def default_config() -> dict[str, Any]:
    """Defaults of a session's configuration."""
    return {
        "domain": "driver",
        "query_type": "weak",
        "acquisition": "information",
        "cost": None,  # the domain's DEFAULT_COST
        "cost_kind": "constant",
        "max_queries": 20,
        "demo_likelihood": "normalized",
        "beta_demo": None,
        "n_samples": 100,
    }


@dataclass
class Live:
    """A session in memory: its learner and a lock serializing its operations."""

    id: str
    config: dict[str, Any]
    learner: Learner
    n_demonstrations: int = 0
    n_answers: int = 0
    n_events: int = 0
    done_reason: str | None = None
    first_value: float | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)
    version: int = -1  # never a stored version: the first refresh replays the whole log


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
        prerender: render the options' animations as soon as a query is chosen, and
            the next question for each answer while the person watches
            (:mod:`dempref.app.speculation`); otherwise only when asked for.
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
        self.resources = Resources(store, cache_dir=cache_dir)
        self.players = Players(store, self.resources, prerender=prerender)
        # Answers first (dempref.app.priority): work ahead of time waits while an answer,
        # a query or a demonstration is in flight.
        self.priority = Priority()
        self.speculator = Speculator(
            self.priority,
            self._render_ahead,
            self.players.cancel_background,
            enabled=prerender,
        )
        self._results = ThreadPoolExecutor(1, thread_name_prefix="dempref-result")

    def close(self) -> None:
        """Stop the background work and release the domains."""
        self.speculator.close()
        self.players.close()
        self._results.shutdown(wait=False, cancel_futures=True)
        self.resources.close()

    # ----- shared resources ------------------------------------------------------------------
    def domain(self, name: str) -> Domain:
        """The shared domain object ``name`` (rollouts under :meth:`domain_lock`)."""
        return self.resources.domain(name)

    def domain_lock(self, name: str) -> threading.Lock:
        """Serializes rollouts of a domain (simulators are not thread-safe)."""
        return self.resources.domain_lock(name)

    def query_set(self, config: dict[str, Any]) -> QuerySet:
        """The session's query set (built once per process)."""
        return self.resources.query_set(config)

    def prepare(self, request: dict[str, Any]) -> Preparation:
        """Start building the query set a session with ``request`` would use (see
        :class:`~dempref.app.resources.Preparation` for its progress)."""
        return self.resources.prepare(self.check_config(request))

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
        return self.resources.feature_scale(config)

    def _describe(self, config: dict[str, Any], features: Any) -> str:
        """One trajectory in words, against the query set's trajectories."""
        reference = self.query_set(config).trajectory_features[:20_000]
        return describe(config["domain"], self.feature_names(config), features, reference)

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
        if config["cost"] is None:
            config["cost"] = DEFAULT_COST.get(domain, 0.0)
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
        """Create a session; returns ``(id, token)``. Waits for the query set if it is
        being built (:meth:`prepare` starts that earlier and shows its progress)."""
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
        live = self.live(session_id)
        with live.lock:
            self._speculate(live, None)  # the first question, while they demonstrate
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
    def _seed(learner: Learner, config: dict[str, Any], step: int, purpose: int = 0) -> None:
        """Give the learner the generator of one step, so a replay draws the same numbers."""
        learner.rng = np.random.default_rng([config["seed"], step, purpose])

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
        with self.resources.lock("session/" + session_id):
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
        self.speculator.drop(session_id)
        with self._live_lock:
            self._live.pop(session_id, None)

    def _apply(self, live: Live, seq: int, kind: str, payload: dict[str, Any]) -> None:
        if kind == "demonstration":
            self._seed(live.learner, live.config, seq)
            live.learner.add_demonstrations(np.asarray(payload["features"])[None, :])
        else:
            self._update(live.learner, live.config, seq, payload["index"], payload["answer"])
        self._count(live, seq, kind, payload)

    @staticmethod
    def _count(live: Live, seq: int, kind: str, payload: dict[str, Any]) -> None:
        if kind == "demonstration":
            live.n_demonstrations += 1
        else:
            live.n_answers += 1
            if live.first_value is None:
                live.first_value = float(payload["value"])
        live.n_events = seq

    # The two steps of Algorithm 1 as functions of a learner, shared by the answers and
    # by their speculative outcomes (which must compute exactly the same).
    def _update(
        self, learner: Learner, config: dict[str, Any], seq: int, index: int, answer: int
    ) -> None:
        self._seed(learner, config, seq)
        learner.update(int(index), int(answer))

    def _next_query(
        self, learner: Learner, config: dict[str, Any], n_answers: int, n_events: int
    ) -> tuple[Selection | None, str | None]:
        """The next selection, or why the session ends (``budget``, ``exhausted``,
        ``stopping_rule``)."""
        if n_answers >= int(config["max_queries"]):
            return None, "budget"
        self._seed(learner, config, n_events, 1)
        try:
            selection = learner.select()
        except InputError:
            return None, "exhausted"
        if learner.should_stop(selection):
            return selection, "stopping_rule"
        return selection, None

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
        if trajectory is not None:
            failed = self.players.failure(session_id, f"t{trajectory}")
            if failed is not None:
                raise Conflict(
                    "this try was not kept: its animation could not be shown, so you could "
                    f"not see what you picked ({failed}) Pick another one."
                )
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
            self._speculate(live, None)  # the first question under the new prior
        return {
            "n_demonstrations": live.n_demonstrations,
            "features": payload["features"],
            "key": f"d{live.n_demonstrations}",
            "description": self._describe(live.config, payload["features"]),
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
                elif not self.speculator.watching(session_id, live.n_events):
                    self._speculate(live, pending)  # e.g. after a restart
                if pending is not None and pending.get("shown_at") is None:
                    pending["shown_at"] = time.time()
                    stored = {k: v for k, v in pending.items() if k not in ("query_id", "created")}
                    self.store.update_pending(session_id, pending["query_id"], stored)
            if live.done_reason is not None:
                return {"done": True, "reason": live.done_reason, "n_answers": live.n_answers}
        return self._describe_query(live, pending)

    def _choose(self, live: Live) -> dict[str, Any] | None:
        """Select the next query (or take the one computed ahead) and store it as pending,
        or finish the session."""
        ahead = self.speculator.claim(live.id, live.n_events, None, None)
        if ahead is not None:
            _, selection, reason = ahead
        else:
            selection, reason = self._next_query(
                live.learner, live.config, live.n_answers, live.n_events
            )
        return self._settle(live, selection, reason)

    def _settle(
        self, live: Live, selection: Selection | None, reason: str | None
    ) -> dict[str, Any] | None:
        """Store ``selection`` as the pending query and start its renders, or finish."""
        if reason is not None:
            self.store.set_done(live.id, reason)
            self._refresh(live)  # the first reason stored stays, from whichever process
            self._results.submit(self._warm_result, live.id)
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
            self.players.prerender(live.id, live.config, f"t{option}")
        self._speculate(live, pending)
        return pending

    # ----- ahead of time ------------------------------------------------------------------------
    def _speculate(self, live: Live, pending: dict[str, Any] | None) -> None:
        """Compute and render, in the background, what each answer to ``pending`` leads to
        (``None``: the first question). Call with ``live.lock`` held."""
        if not self.speculator.enabled or live.done_reason is not None:
            return
        config, base = live.config, _fork(live.learner)
        n_answers, n_events = live.n_answers, live.n_events

        def keys(selection: Selection | None, reason: str | None) -> list[str]:
            if selection is None or reason is not None:
                return []
            return [f"t{o}" for o in base.query_set.options(selection.index)]

        if pending is None:

            def first(
                outcome: Outcome, on_request: bool
            ) -> tuple[None, Selection | None, str | None]:
                learner = _fork(base, self.selection_threads if on_request else 1)
                selection, reason = self._next_query(learner, config, n_answers, n_events)
                outcome.keys = keys(selection, reason)
                return None, selection, reason

            self.speculator.submit(Round(live.id, n_events, None, [Outcome(None)], first))
            return

        index = int(pending["index"])

        def after(
            outcome: Outcome, on_request: bool
        ) -> tuple[Learner, Selection | None, str | None]:
            learner = _fork(base, self.selection_threads if on_request else 1)
            self._update(learner, config, n_events + 1, index, outcome.answer)
            selection, reason = self._next_query(learner, config, n_answers + 1, n_events + 1)
            outcome.keys = keys(selection, reason)
            return learner, selection, reason

        # Likeliest answer first: its mean probability under the belief samples.
        log_probs = base.choice.log_probs(base.samples.weights, base.query_set.query(index)[None])
        probabilities = np.exp(log_probs).mean(axis=0)[0]
        answers = [0, 1, ABOUT_EQUAL] if config["query_type"] == "weak" else [0, 1]
        outcomes = [Outcome(a, float(probabilities[a])) for a in answers]
        self.speculator.submit(Round(live.id, n_events, index, outcomes, after))

    def _render_ahead(self, session_id: str, key: str) -> None:
        row = self.store.session(session_id)
        if row is not None:
            self.players.render_ahead(session_id, row.config, key)

    def _warm_result(self, session_id: str) -> None:
        """Compute the result page's robot choice now the session is finished."""
        try:
            with self.priority.foreground():
                live = self.live(session_id)
                self.players.prerender(live.id, live.config, self.robot_choice(live)["key"])
        except (AppError, InputError, sqlite3.Error):
            pass  # computed again, with the error shown, when the page asks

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
            ahead = self.speculator.claim(live.id, live.n_events, int(pending["index"]), code)
            if ahead is not None:
                learner, selection, reason = ahead
                learner.n_threads = self.selection_threads
                live.learner = learner
                self._count(live, seq, "answer", payload)
            else:
                self._apply(live, seq, "answer", payload)
                selection, reason = self._next_query(
                    live.learner, live.config, live.n_answers, live.n_events
                )
            self._settle(live, selection, reason)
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
                self.speculator.drop(session_id)
                self._results.submit(self._warm_result, session_id)
        return self.state(session_id)

    # ----- gallery, result ----------------------------------------------------------------------
    def gallery(self, session_id: str, n: int = 6) -> dict[str, Any]:
        """``n`` random trajectories of the query set to pick a demonstration from."""
        live = self.live(session_id)
        features = live.learner.query_set.trajectory_features
        rng = np.random.default_rng([live.config["seed"], 1_000_000 + live.n_demonstrations])
        picks = rng.choice(len(features), size=min(n, len(features)), replace=False)
        names = self.feature_names(live.config)
        for i in picks:
            self.players.prerender(session_id, live.config, f"t{int(i)}")
        return {
            "trajectories": [
                {
                    "trajectory": int(i),
                    "player_url": f"/api/sessions/{session_id}/media/t{int(i)}",
                    "media_url": f"/api/sessions/{session_id}/media/t{int(i)}/animation.gif",
                    "features": dict(zip(names, features[i].tolist(), strict=True)),
                    "description": self._describe(live.config, features[i]),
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
                "description": self._describe(live.config, choice["features"]),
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
        with self.resources.lock(f"choice/{live.id}/{key}"):  # once, if asked twice at once
            cached = self.store.media(live.id, key, "choice")
            if cached is not None:
                return cached[1]
            choice = self._robot_choice(live, key)
            self.store.put_media(live.id, key, "choice", b"", choice)
        return choice

    def _robot_choice(self, live: Live, key: str) -> dict[str, Any]:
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

            # Its own domain object, so that hundreds of rollouts do not hold up the
            # animations and teleoperation of other sessions on the shared one.
            name = live.config["domain"]
            domain = self.domain(name + OPTIMIZER)
            with self.domain_lock(name + OPTIMIZER):
                optimized = optimize_trajectory(
                    domain,
                    estimate,
                    n_restarts=2,
                    max_evaluations=OPTIMIZE_EVALUATIONS[bool(domain.smooth)],
                    rng=np.random.default_rng([live.config["seed"], live.n_events, 2]),
                )
            if float(optimized.features @ estimate) > float(np.dot(choice["features"], estimate)):
                choice = {
                    "source": "optimized under the learned reward",
                    "key": key,
                    "params": np.asarray(optimized.params).tolist(),
                    "features": np.asarray(optimized.features).tolist(),
                }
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
    def media(self, session_id: str, key: str, kind: str) -> tuple[bytes, dict[str, Any]]:
        """Media ``kind`` (``strip``, ``gif``, ``mp4``) of ``key``, rendered once and stored."""
        return self.players.media(session_id, key, kind)

    def player(self, session_id: str, key: str) -> dict[str, Any]:
        """What the browser's player needs to show ``key`` (:meth:`Players.player`)."""
        return self.players.player(session_id, key)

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


OPTIMIZER = "#optimizer"
"""Suffix of the domain objects that optimize the robot's choice (see :meth:`_robot_choice`)."""


def _fork(learner: Learner, n_threads: int | None = 1) -> Learner:
    """A copy of ``learner`` that an update or a selection leaves the original unchanged
    by (beliefs and samples are immutable; the list of asked queries is copied), scanning
    in ``n_threads`` threads (the choice does not depend on the number of threads)."""
    fork = copy.copy(learner)
    fork.excluded = list(learner.excluded)
    fork.n_threads = n_threads
    return fork
