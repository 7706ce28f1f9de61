"""Work done ahead of time while a person watches: the next question for each answer.

While a person watches the options of a question, the app computes, for each
answer they may give, the belief update and the next question, and renders
that question's options; when they answer, the next question is ready and
playable at once. Before the first question (while they demonstrate) it
computes and renders the first question the same way.

How it behaves (a crowd load test builds on this):

* **Lower priority than a person's requests.** All of it runs on one
  background thread (at :data:`NICENESS` more than the process, where the
  platform allows), never on a thread that serves requests. Before every
  step — one outcome (belief update and query selection, single-threaded),
  or one render — the thread waits until no request of a person has been in
  flight for :data:`CALM` seconds: the server counts its heavy requests in
  and out of :class:`~dempref.app.priority.Priority` (answers first). A
  crowd leaves no such pause, so there the thread does nothing. The renders it
  starts carry a background :class:`~dempref.domains.rendering.RenderTicket`,
  so the GL thread serves a person's renders first, frame by frame. Work done
  for someone still watching thus yields to answers that are waiting; under a
  crowd it does not happen, and each answer is computed when it comes, as
  without speculation.
* **Bounded.** One :class:`Round` per session, for its open question: a new
  question replaces the session's round and cancels what is left of the old
  one (steps not started are dropped, its background renders cancelled
  through their tickets). At most :data:`MAX_ROUNDS` rounds wait in all (the
  oldest is dropped beyond). A round holds one :class:`Outcome` per possible
  answer (2 or 3; one for the first question) and renders at most the two
  options of each, right after computing it.
* **Exact.** An outcome is computed by the same code the answer would run
  (the session manager's), on a copy of the session's learner, with the same
  generators seeded from ``(seed, step)``: adopting it gives the belief and
  the question that computing them on demand gives, and the event log still
  replays to it after a restart. Outcomes are computed likeliest answer first
  (mean probability of the answer under the current belief samples).
* **Claimed by the answer.** :meth:`Speculator.claim` takes the answer's
  outcome out of the session's round: done — used; being computed — waited
  for; not started — the request computes it itself. The rest of the round is
  cancelled, and renders of the chosen question still running are promoted to
  the foreground by whoever asks for them.
* **Idle work last.** With no round waiting, the thread takes steps of *idle
  work* (:meth:`Speculator.add_idle`), one at a time and under the same calm
  rule: the app renders the first stage's trajectories of a simulator whose
  animations are rendered on the server, so that later questions on them play
  at once. A round always goes first.
* **Exact, for a set that grows.** An outcome is computed over the last stage
  of the session's query set built when it runs (:mod:`dempref.app.replay`);
  the question records that stage, so the log replays to it.
"""

from __future__ import annotations

import os
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

from dempref.app.priority import Priority

CALM = 0.25
"""Seconds without a request of a person before the background thread takes a step. A
person watching a question leaves seconds; a crowd answering leaves fewer, shorter gaps,
and a step (a query search, tens to hundreds of milliseconds) started in one would compete
with the answers that come next."""

MAX_ROUNDS = 64
"""Rounds (sessions with a question being watched) waiting for the background thread."""

NICENESS = 4
"""How much nicer than its process the background thread runs (Linux: per thread). Mild on
purpose: the :class:`~dempref.app.priority.Priority` wait already keeps it from starting
work while a request runs, and this only tips the scheduler towards a request that arrives
meanwhile (about 2.4 to 1), without starving it behind other batch work on the machine."""


QUEUED, RUNNING, DONE = "queued", "running", "done"


@dataclass(eq=False)
class Outcome:
    """What one answer (``None``: no answer, the first question) leads to.

    Attributes:
        answer: the answer code, or ``None``.
        probability: its mean probability under the belief (the order of work).
        state: ``queued``, ``running`` or ``done``.
        value: what the computation returned (the manager's own result).
        keys: media keys to render once computed.
    """

    answer: int | None
    probability: float = 1.0
    state: str = QUEUED
    value: Any = None
    error: BaseException | None = None
    keys: list[str] = field(default_factory=list)
    finished: threading.Event = field(default_factory=threading.Event)


@dataclass(eq=False)
class Round:
    """The outcomes of one session's open question (at event count ``seq``, query ``index``).

    ``compute(outcome, on_request)`` returns the outcome's value and sets
    ``outcome.keys``; it runs on the background thread (``on_request`` false:
    one thread, low priority), or on the request's thread when claimed before
    it started (``on_request`` true: as fast as the request may go).
    """

    session_id: str
    seq: int
    index: int | None
    outcomes: list[Outcome]
    compute: Callable[[Outcome, bool], Any]
    cancelled: bool = False
    lock: threading.Lock = field(default_factory=threading.Lock)

    def start(self, outcome: Outcome) -> bool:
        """Mark ``outcome`` as being computed, unless it was claimed or dropped."""
        with self.lock:
            if self.cancelled or outcome.state != QUEUED:
                return False
            outcome.state = RUNNING
            return True

    def run(self, outcome: Outcome, *, on_request: bool = False) -> None:
        try:
            outcome.value = self.compute(outcome, on_request)
        except BaseException as exc:  # noqa: BLE001 - the claimer recomputes and sees it
            outcome.error = exc
        with self.lock:
            outcome.state = DONE
        outcome.finished.set()


class Speculator:
    """The background thread and the rounds it works on.

    Args:
        priority: the requests of people in flight, which the thread yields to.
        render: ``render(session_id, key)``: make a media key's player now, in
            this thread, at background priority.
        cancel_renders: ``cancel_renders(session_id, keys)``: drop background
            renders nobody waits for.
        enabled: speculate at all (off: every claim computes on demand).
        max_rounds: rounds waiting at most.
    """

    def __init__(
        self,
        priority: Priority,
        render: Callable[[str, str], None],
        cancel_renders: Callable[[str, set[str]], None],
        *,
        enabled: bool = True,
        max_rounds: int = MAX_ROUNDS,
    ) -> None:
        self.priority = priority
        self.render = render
        self.cancel_renders = cancel_renders
        self.enabled = enabled
        self.max_rounds = max_rounds
        self._rounds: OrderedDict[str, Round] = OrderedDict()  # waiting, oldest first
        self._current: dict[str, Round] = {}  # each session's latest round
        self._cond = threading.Condition()
        self._closed = False
        self._working = False
        self._thread: threading.Thread | None = None
        self._idle: OrderedDict[str, Iterator[Callable[[], None]]] = OrderedDict()
        self.adopted = 0
        """Claims that found their outcome computed or being computed in the background."""

    def close(self) -> None:
        with self._cond:
            self._closed = True
            for round_ in self._current.values():
                round_.cancelled = True
            self._cond.notify_all()

    # ----- rounds ------------------------------------------------------------------------------
    def submit(self, round_: Round) -> None:
        """Work on ``round_`` in the background, replacing the session's earlier round."""
        if not self.enabled or self._closed:
            return
        dropped = []
        with self._cond:
            old = self._current.get(round_.session_id)
            if old is not None:
                dropped.append(old)
            self._rounds.pop(round_.session_id, None)
            self._rounds[round_.session_id] = round_
            self._current[round_.session_id] = round_
            while len(self._rounds) > self.max_rounds:
                _, oldest = self._rounds.popitem(last=False)
                dropped.append(oldest)
                if self._current.get(oldest.session_id) is oldest:
                    del self._current[oldest.session_id]
            self._ensure_thread()
            self._cond.notify_all()
        for old in dropped:
            self._cancel(old)

    def claim(self, session_id: str, seq: int, index: int | None, answer: int | None) -> Any:
        """The value of the session's outcome for ``answer`` to the question at ``seq``
        (``index``), computed now if the background thread had not started it; ``None``
        if there is no such round. The rest of the round is cancelled."""
        with self._cond:
            round_ = self._current.get(session_id)
            if round_ is None or round_.seq != seq or round_.index != index:
                return None
            del self._current[session_id]
            self._rounds.pop(session_id, None)
            self._cond.notify_all()
        outcome = next((o for o in round_.outcomes if o.answer == answer), None)
        with round_.lock:
            round_.cancelled = True  # nothing else of it starts
            state = None if outcome is None else outcome.state
            if state == QUEUED:
                outcome.state = RUNNING
        kept = set(outcome.keys) if outcome is not None else set()
        self._cancel(round_, keep=kept)
        if outcome is None:
            return None
        if state == QUEUED:
            round_.run(outcome, on_request=True)  # on this thread, as the request would
        else:
            outcome.finished.wait()
            self.adopted += 1
        if outcome.error is not None:
            raise outcome.error
        return outcome.value

    def watching(self, session_id: str, seq: int) -> bool:
        """Whether the session has a round for its question at event count ``seq``."""
        with self._cond:
            round_ = self._current.get(session_id)
            return round_ is not None and round_.seq == seq

    def drop(self, session_id: str) -> None:
        """Forget the session's round (the session changed in a way it did not foresee)."""
        with self._cond:
            round_ = self._current.pop(session_id, None)
            self._rounds.pop(session_id, None)
            self._cond.notify_all()
        if round_ is not None:
            self._cancel(round_)

    def _cancel(self, round_: Round, keep: set[str] = frozenset()) -> None:
        with round_.lock:
            round_.cancelled = True
            keys = {k for o in round_.outcomes for k in o.keys} - set(keep)
        if keys:
            self.cancel_renders(round_.session_id, keys)

    def add_idle(self, name: str, steps: Iterator[Callable[[], None]]) -> None:
        """Take the steps of ``steps`` when no round waits, one per calm moment (``name``:
        added once; a name added again while its work runs is ignored)."""
        if not self.enabled or self._closed:
            return
        with self._cond:
            if name in self._idle:
                return
            self._idle[name] = steps
            self._ensure_thread()
            self._cond.notify_all()

    @property
    def n_idle(self) -> int:
        """Idle works not finished."""
        with self._cond:
            return len(self._idle)

    def _idle_step(self) -> Callable[[], None] | None:
        """The next step of the oldest idle work (None when there is none); call holding
        ``_cond``."""
        while self._idle:
            name, steps = next(iter(self._idle.items()))
            step = next(steps, None)
            if step is not None:
                return step
            del self._idle[name]  # done; the name may be added again
        return None

    # ----- the background thread ---------------------------------------------------------------
    def _ensure_thread(self) -> None:
        if self._thread is None or not self._thread.is_alive():
            self._thread = threading.Thread(
                target=self._loop, name="dempref-speculation", daemon=True
            )
            self._thread.start()

    def _loop(self) -> None:
        _lower_priority()
        while True:
            with self._cond:
                while not self._rounds and not self._idle and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
            self._wait_calm()  # before choosing: the oldest round still waiting then
            with self._cond:
                if not self._rounds:
                    idle = self._idle_step()
                    if idle is None:
                        continue
                    self._working = True
                else:
                    idle = None
                    _, round_ = self._rounds.popitem(last=False)
                    self._working = True
            if idle is not None:
                try:
                    idle()
                except Exception:  # noqa: BLE001, S110 - idle work is a courtesy; go on
                    pass
                finally:
                    with self._cond:
                        self._working = False
                        self._cond.notify_all()
                continue
            try:
                for step in _steps(round_, self.render):
                    self._wait_calm()
                    if round_.cancelled:
                        break
                    step()
            finally:
                with self._cond:
                    self._working = False
                    self._cond.notify_all()

    def _wait_calm(self) -> None:
        """Until no request of a person has been in flight for :data:`CALM` seconds (at
        once when none has been for that long: the steps of a round follow each other
        without a pause while the person only watches)."""
        while not self._closed:
            self.priority.wait_quiet()
            seen = self.priority.entered
            quiet = self.priority.quiet_for()
            if quiet < CALM:
                time.sleep(CALM - quiet)
            if self.priority.active == 0 and self.priority.entered == seen:
                return

    def wait_idle(self, timeout: float | None = None, *, idle_work: bool = False) -> bool:
        """Wait until no round waits or is being worked on (tests, benchmarks); with
        ``idle_work``, until the idle work is done too."""
        with self._cond:
            return self._cond.wait_for(
                lambda: not self._rounds and not self._working and not (idle_work and self._idle),
                timeout,
            )

    @property
    def n_waiting(self) -> int:
        """Rounds waiting for the background thread."""
        return len(self._rounds)


def _steps(round_: Round, render: Callable[[str, str], None]) -> Iterator[Callable[[], None]]:
    """The round's work in order: each outcome (likeliest first), then its renders.

    An outcome is playable once computed and rendered: this order makes each one
    playable no later than computing them all first would, and the likeliest one a
    few outcome computations sooner (renders take most of the time: Tosser's, about
    0.4 s each on an idle core, against 0.1 to 0.3 s for an outcome).
    """
    ordered = sorted(round_.outcomes, key=lambda o: -o.probability)

    def compute(outcome: Outcome) -> None:
        if round_.start(outcome):  # now, not when listed: a claim may take it meanwhile
            round_.run(outcome)

    seen: set[str] = set()
    for outcome in ordered:
        yield lambda outcome=outcome: compute(outcome)
        if outcome.state != DONE or outcome.error is not None:
            continue  # claimed meanwhile (its claimer renders), or failed
        for key in outcome.keys:
            if key not in seen:
                seen.add(key)
                yield lambda key=key: render(round_.session_id, key)


def _lower_priority() -> None:
    """Lower this thread's OS priority by :data:`NICENESS` (Linux: niceness is per thread)."""
    native_id = getattr(threading, "get_native_id", None)
    if native_id is None or not hasattr(os, "setpriority"):
        return
    try:
        tid = native_id()
        os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + NICENESS)
    except OSError:
        pass  # not permitted here: the Priority wait still orders the work
