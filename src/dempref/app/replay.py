"""The session log and its replay: a session in memory is its stored events applied in order.

A session is a stored configuration plus an event log (demonstrations, then
answers). Its :class:`~dempref.learner.Learner` lives in memory
(:class:`Live`) and is rebuilt from the log after a restart. Every operation
that draws random numbers gets its own generator seeded from ``(seed, step)``
(:func:`seed_step`), so replaying the log gives the identical belief.

Other processes may serve the same database. Before an operation decides
anything, it compares the session's stored version with the one in memory and
replays the events it missed (:meth:`SessionLog.refresh`), so every process
decides from the committed log, exactly as one server would.

A simulator domain's query set grows in stages (:mod:`dempref.app.resources`).
The learner of a session over stage ``s`` is the new learner over that stage's
set with every event of the log replayed (:meth:`SessionLog.learner_at`): a
session moves to a later stage by that replay (:meth:`SessionLog.upgrade`).
Every question records the stage it was chosen from (``stage`` in the pending
query and in its answer), and a session is rebuilt over the last stage its log
records, so a restarted server, or another process, has the same belief and
asks the same questions.

The two steps of Algorithm 1 are functions of a learner here (:func:`update`,
:func:`next_query`), shared by the answers and by their outcomes computed ahead
of time (:mod:`dempref.app.speculation`), which must compute exactly the same.

A finished session can ask more: a ``more`` event in the log records why it had
ended and how many more questions the person asked for. From then on the session's
*rules* (:attr:`Live.rules`: its configuration as the log has changed it) ask that
many more, without the stopping rule; a replay reaches the same rules, so a
restarted server asks the same questions.
"""

from __future__ import annotations

import copy
import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dempref.app.config import new_learner
from dempref.app.errors import NotFound
from dempref.app.resources import Resources
from dempref.app.store import Store
from dempref.core.search import Selection
from dempref.errors import InputError
from dempref.learner import Learner


@dataclass
class Live:
    """A session in memory: its learner and a lock serializing its operations.

    ``rules`` is what :func:`next_query` follows: the configuration, with the limit and
    the stopping rule as the person's requests for more questions changed them.
    """

    id: str
    config: dict[str, Any]
    learner: Learner
    n_demonstrations: int = 0
    n_answers: int = 0
    n_events: int = 0
    done_reason: str | None = None
    first_value: float | None = None
    stage: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock)
    version: int = -1  # never a stored version: the first refresh replays the whole log
    rules: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.rules:
            self.rules = dict(self.config)


def seed_step(learner: Learner, config: dict[str, Any], step: int, purpose: int = 0) -> None:
    """Give the learner the generator of one step, so a replay draws the same numbers."""
    learner.rng = np.random.default_rng([config["seed"], step, purpose])


def update(learner: Learner, config: dict[str, Any], seq: int, index: int, answer: int) -> None:
    """Condition ``learner`` on the answer of event ``seq`` to query ``index``."""
    seed_step(learner, config, seq)
    learner.update(int(index), int(answer))


def next_query(
    learner: Learner, rules: dict[str, Any], n_answers: int, n_events: int
) -> tuple[Selection | None, str | None]:
    """The next selection, or why the session ends (``budget``, ``exhausted``,
    ``stopping_rule``, or ``more``: the extra questions asked for are answered).

    ``rules``: the session's :attr:`Live.rules` (a configuration will do)."""
    if n_answers >= int(rules["max_queries"]):
        return None, rules.get("limit_reason", "budget")
    seed_step(learner, rules, n_events, 1)
    try:
        selection = learner.select()
    except InputError:
        return None, "exhausted"
    if rules.get("stopping", True) and learner.should_stop(selection):
        return selection, "stopping_rule"
    return selection, None


def more_rules(rules: dict[str, Any], n_answers: int, payload: dict[str, Any]) -> dict[str, Any]:
    """The rules after a ``more`` event: ``payload["more"]`` questions beyond the
    ``n_answers`` given, without the stopping rule (which had its say)."""
    return {
        **rules,
        "max_queries": n_answers + int(payload["more"]),
        "stopping": False,
        "limit_reason": "more",
    }


def apply_event(
    learner: Learner, config: dict[str, Any], seq: int, kind: str, payload: Any
) -> None:
    """Condition ``learner`` on event ``seq`` of the log (a demonstration, an answer, or a
    request for more questions, which leaves the belief unchanged)."""
    if kind == "demonstration":
        seed_step(learner, config, seq)
        learner.add_demonstrations(np.asarray(payload["features"])[None, :])
    elif kind == "more":
        pass  # the belief is unchanged; count() changes the rules
    else:
        update(learner, config, seq, payload["index"], payload["answer"])


def recorded_stage(pending: dict[str, Any] | None, events: list[Any]) -> int:
    """The last stage a session's log records: of its pending question, else of its last
    answer (0 for a log without stages)."""
    stages = [int(e.payload.get("stage", 0)) for e in events if e.kind == "answer"]
    if pending is not None:
        stages.append(int(pending.get("stage", 0)))
    return max(stages, default=0)


def fork(learner: Learner, n_threads: int | None = 1) -> Learner:
    """A copy of ``learner`` that an update or a selection leaves the original unchanged
    by (beliefs and samples are immutable; the list of asked queries is copied), scanning
    in ``n_threads`` threads (the choice does not depend on the number of threads)."""
    fork = copy.copy(learner)
    fork.excluded = list(learner.excluded)
    fork.n_threads = n_threads
    return fork


def count(live: Live, seq: int, kind: str, payload: dict[str, Any]) -> None:
    """Count event ``seq`` in ``live`` (its learner already holds it)."""
    if kind == "demonstration":
        live.n_demonstrations += 1
    elif kind == "more":
        live.rules = more_rules(live.rules, live.n_answers, payload)
    else:
        live.n_answers += 1
        if live.first_value is None:
            live.first_value = float(payload["value"])
    live.n_events = seq


class SessionLog:
    """The sessions of this process in memory, each brought up to its committed log.

    Args:
        store: the database.
        resources: domains and query sets (a session's learner is built over its set).
        selection_threads: threads one query selection may use (the learners'
            ``n_threads``).
    """

    def __init__(
        self, store: Store, resources: Resources, *, selection_threads: int | None
    ) -> None:
        self.store = store
        self.resources = resources
        self.selection_threads = selection_threads
        self._live: dict[str, Live] = {}
        self._lock = threading.Lock()

    def live(self, session_id: str) -> Live:
        """The in-memory session, rebuilt from the store if needed and brought up to the
        committed log (which another process may have moved)."""
        live = self.cached(session_id)
        if live is None:
            live = self._build(session_id)
        with live.lock:
            self.refresh(live)
        return live

    def cached(self, session_id: str) -> Live | None:
        """The in-memory session as it is, if this process holds it."""
        with self._lock:
            return self._live.get(session_id)

    def _build(self, session_id: str) -> Live:
        with self.resources.lock("session/" + session_id):
            with self._lock:
                if session_id in self._live:
                    return self._live[session_id]
            row = self.store.session(session_id)
            if row is None:
                raise NotFound(f"session {session_id!r} does not exist.")
            stage = recorded_stage(self.store.pending(session_id), self.store.events(session_id))
            learner = new_learner(
                row.config,
                self.resources.query_set(row.config, stage),
                n_threads=self.selection_threads,
            )
            live = Live(session_id, row.config, learner, stage=stage)
            self.refresh(live)
            with self._lock:
                self._live[session_id] = live
            return live

    def refresh(self, live: Live) -> None:
        """Replay the events committed since ``live`` last looked (hold ``live.lock``).

        The version is read before the events: an event committed in between is
        replayed now and the next look finds nothing more to replay.
        """
        version, done_reason = self.store.version(live.id)
        if version == live.version:
            return
        events = self.store.events(live.id, after=live.n_events)
        stage = recorded_stage(self.store.pending(live.id), events)
        if stage > live.stage:  # another process moved the session to a later stage
            for event in events:
                count(live, event.seq, event.kind, event.payload)
            self.move(live, stage)
        else:
            for event in events:
                self.apply(live, event.seq, event.kind, event.payload)
        live.done_reason = done_reason
        live.version = version

    def apply(self, live: Live, seq: int, kind: str, payload: dict[str, Any]) -> None:
        """Condition the learner on event ``seq`` and count it."""
        apply_event(live.learner, live.config, seq, kind, payload)
        count(live, seq, kind, payload)

    def learner_at(
        self,
        config: dict[str, Any],
        stage: int,
        events: list[tuple[int, str, dict[str, Any]]],
        *,
        n_threads: int | None,
    ) -> Learner:
        """The learner of a session over stage ``stage`` of its query set, conditioned on
        ``events`` ``(seq, kind, payload)`` in order (waits for the stage's set)."""
        learner = new_learner(config, self.resources.query_set(config, stage), n_threads=n_threads)
        for seq, kind, payload in events:
            apply_event(learner, config, seq, kind, payload)
        return learner

    def move(self, live: Live, stage: int) -> None:
        """Put ``live`` over stage ``stage``: its log replayed there (hold ``live.lock``)."""
        events = [
            (e.seq, e.kind, e.payload) for e in self.store.events(live.id) if e.seq <= live.n_events
        ]
        live.learner = self.learner_at(live.config, stage, events, n_threads=live.learner.n_threads)
        live.stage = stage

    def upgrade(self, live: Live) -> bool:
        """Move ``live`` to the last stage built, if that is a later one; whether it moved
        (hold ``live.lock``; call only where a new question is to be chosen)."""
        ready = self.resources.ready_stage(live.config)
        if ready <= live.stage:
            return False
        self.move(live, ready)
        return True

    def forget(self, session_id: str) -> None:
        """Drop the in-memory session (it is rebuilt from the store on next use)."""
        with self._lock:
            self._live.pop(session_id, None)
