"""The app's sessions, between the HTTP routes (or the terminal) and the learner.

:class:`SessionManager` creates and authenticates sessions, and composes the
rooms that do the rest, each with one job:

- :class:`~dempref.app.resources.Resources`: domains and query sets, built once
  with progress;
- :class:`~dempref.app.replay.SessionLog`: the sessions in memory, replayed from
  their committed event logs;
- :class:`~dempref.app.players.Players`: the media service, owner of every
  render and render ahead of time;
- :class:`~dempref.app.demonstrations.Demonstrations`: demonstrations and the
  gallery they are picked from;
- :class:`~dempref.app.questions.Questions`: query choice, answers, stopping,
  with :class:`~dempref.app.speculation.Speculator` computing the next question
  for each answer ahead of time;
- :class:`~dempref.app.results.Results`: the result page and the export.

A session's configuration, and its learner, come from :mod:`dempref.app.config`.
Answers come first: work ahead of time waits while an answer, a query or a
demonstration is in flight (:mod:`dempref.app.priority`).
"""

from __future__ import annotations

import functools
import secrets
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from dempref.app.config import Offer, check_config, offered_domains
from dempref.app.demonstrations import Demonstrations
from dempref.app.errors import AppError, BadRequest, Conflict, Forbidden, NotFound
from dempref.app.facts import UPLOAD_PREFIX, domain_facts
from dempref.app.players import Players
from dempref.app.priority import Priority
from dempref.app.questions import Questions
from dempref.app.replay import Live, SessionLog
from dempref.app.resources import Preparation, Resources
from dempref.app.results import Results
from dempref.app.security import check_token, new_token, token_hash
from dempref.app.speculation import Speculator
from dempref.app.store import Store
from dempref.core import kernels
from dempref.domains import Domain
from dempref.util._checks import check_positive_int

__all__ = [
    "UPLOAD_PREFIX",
    "AppError",
    "BadRequest",
    "Conflict",
    "Forbidden",
    "NotFound",
    "SessionManager",
]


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
        sim_queries: at most this many candidates for slow domains
            (``Domain.speed == "slow"``), whose rollouts step a simulator.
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
        self.offer = Offer(
            tuple(domains or offered_domains()),
            n_queries=n_queries,
            sim_queries=sim_queries,
            query_seed=query_seed,
        )
        self.resources = Resources(store, cache_dir=cache_dir)
        self.log = SessionLog(store, self.resources, selection_threads=self.selection_threads)
        self.players = Players(store, self.resources, prerender=prerender)
        # Answers first (dempref.app.priority): work ahead of time waits while an answer,
        # a query or a demonstration is in flight.
        self.priority = Priority()
        self.speculator = Speculator(
            self.priority,
            self.players.render_ahead,
            self.players.cancel_background,
            enabled=prerender,
        )
        self.results = Results(store, self.resources, self.log, self.players, self.priority)
        self.questions = Questions(
            store,
            self.resources,
            self.log,
            self.players,
            self.speculator,
            self.results,
            selection_threads=self.selection_threads,
        )
        self.demonstrations = Demonstrations(
            store, self.resources, self.log, self.players, self.questions
        )
        self._warm_up: threading.Thread | None = None
        self._warm_up_lock = threading.Lock()

    @property
    def domains(self) -> tuple[str, ...]:
        """The domains new sessions may use."""
        return self.offer.domains

    def close(self) -> None:
        """Stop the background work and release the domains."""
        self.speculator.close()
        self.players.close()
        self.results.close()
        self.resources.close()

    # ----- shared resources ------------------------------------------------------------------
    def warm_up(self) -> threading.Thread:
        """Load what a visitor's first question needs in a background thread, once: the
        query search's kernels (:func:`dempref.core.kernels.warm_up`, seconds in a fresh
        process). Called when a page shows the robots or a set is prepared, so that it
        overlaps the choice of a robot and its first stage rather than following them."""
        with self._warm_up_lock:
            if self._warm_up is None:
                self._warm_up = threading.Thread(
                    target=kernels.warm_up, name="dempref-warm-up", daemon=True
                )
                self._warm_up.start()
            return self._warm_up

    def domain(self, name: str) -> Domain:
        """The shared domain object ``name`` (rollouts under :meth:`domain_lock`)."""
        return self.resources.domain(name)

    def prepare(self, request: dict[str, Any]) -> Preparation:
        """Start building the query set a session with ``request`` would use (see
        :class:`~dempref.app.resources.Preparation` for its progress)."""
        return self.resources.prepare(self.check_config(request))

    # ----- creation ---------------------------------------------------------------------------
    def check_config(self, request: dict[str, Any]) -> dict[str, Any]:
        """A complete, validated configuration from a (partial) request
        (:func:`~dempref.app.config.check_config`)."""
        return check_config(request, self.offer, self.store)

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
        self.resources.query_set(config)  # fail now, not at the first question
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
            self.questions.speculate(live, None)  # the first question, while they demonstrate
        renders = self.players.first_stage_renders(config)
        if renders is not None:  # then, when nothing else waits, the first stage's animations
            self.speculator.add_idle(*renders)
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

    # ----- sessions in memory ------------------------------------------------------------------
    def live(self, session_id: str) -> Live:
        """The in-memory session, brought up to the committed log
        (:meth:`~dempref.app.replay.SessionLog.live`)."""
        return self.log.live(session_id)

    def forget(self, session_id: str) -> None:
        """Drop the in-memory session (it is rebuilt from the store on next use)."""
        self.speculator.drop(session_id)
        self.log.forget(session_id)

    def state(self, session_id: str) -> dict[str, Any]:
        """The session's state: counts, current estimate, ``done``."""
        live = self.live(session_id)
        weights = live.learner.linear_weights()  # a GP reward: its samples' linear fits
        facts = domain_facts(live.config["domain"])
        mode = facts.teleoperation
        return {
            "id": session_id,
            "config": {k: v for k, v in live.config.items() if k != "seed"},
            "feature_names": self.resources.feature_names(live.config),
            "teleoperation": mode is not None,
            "teleop_mode": mode,
            "live": facts.presentation.live,  # the page's live controls (static/teleop.js)
            "n_demonstrations": live.n_demonstrations,
            "n_answers": live.n_answers,
            "estimate": live.learner.estimate().tolist(),
            "uncertainty": weights.std(axis=0).tolist(),
            "done": live.done_reason is not None,
            "reason": live.done_reason,
        }

    # ----- the rooms' operations ----------------------------------------------------------------
    @_foreground
    def add_demonstration(
        self,
        session_id: str,
        *,
        params: Any = None,
        controls: Any = None,
        trajectory: int | None = None,
    ) -> dict[str, Any]:
        """Condition on one demonstration (:meth:`Demonstrations.add`)."""
        return self.demonstrations.add(
            session_id, params=params, controls=controls, trajectory=trajectory
        )

    def gallery(self, session_id: str, n: int = 6) -> dict[str, Any]:
        """``n`` random trajectories of the query set to pick a demonstration from."""
        return self.demonstrations.gallery(session_id, n)

    def query_ready(self, session_id: str) -> bool:
        """Whether :meth:`query` is cheap now (:meth:`Questions.query_ready`)."""
        return self.questions.query_ready(session_id)

    @_foreground
    def query(self, session_id: str) -> dict[str, Any]:
        """The pending query (chosen now if there is none), or ``{"done": True, "reason"}``."""
        return self.questions.query(session_id)

    @_foreground
    def answer(
        self,
        session_id: str,
        query_id: str,
        answer: int | str,
        *,
        extra: Callable[[dict[str, Any]], list[tuple[str, tuple]]] | None = None,
    ) -> dict[str, Any]:
        """Record an answer and choose the next query (:meth:`Questions.answer`)."""
        return self.questions.answer(session_id, query_id, answer, extra=extra)

    def stop(self, session_id: str) -> dict[str, Any]:
        """The person stops: the session is finished. Returns its state."""
        self.questions.stop(session_id)
        return self.state(session_id)

    def more(self, session_id: str, n_questions: int) -> dict[str, Any]:
        """The person asks for more questions after the session ended
        (:meth:`Questions.more`). Returns its state."""
        self.questions.more(session_id, n_questions)
        return self.state(session_id)

    def result(self, session_id: str, *, wait: bool = False) -> dict[str, Any]:
        """The learned weights with their spread, and the trajectory the robot now chooses
        (the best of the query set while the optimized one is computed, unless ``wait``)."""
        return self.results.result(session_id, wait=wait)

    def robot_choice(self, session_id: str) -> dict[str, Any]:
        """The trajectory the robot now chooses, with ``optimizing`` while it is computed."""
        return self.results.choice(session_id)

    def weights_plot(self, session_id: str) -> bytes:
        """PNG of the belief over the weights (stored per number of events)."""
        return self.results.weights_plot(session_id)

    def reward_plot(self, session_id: str) -> bytes:
        """PNG of the learned reward along each feature (stored per number of events)."""
        return self.results.reward_plot(session_id)

    def export(self, session_id: str) -> dict[str, Any]:
        """Everything of a session (:meth:`Results.export`)."""
        return self.results.export(session_id)

    def media(self, session_id: str, key: str, kind: str) -> tuple[bytes, dict[str, Any]]:
        """Media ``kind`` (``strip``, ``gif``, ``mp4``) of ``key``, rendered once and stored."""
        return self.players.media(session_id, key, kind)

    def player(self, session_id: str, key: str) -> dict[str, Any]:
        """What the browser's player needs to show ``key`` (:meth:`Players.player`)."""
        return self.players.player(session_id, key)
