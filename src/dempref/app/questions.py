"""The questions of a session: which query to ask, its answers, and when to stop.

The pending query is stored, so the same question is served after a restart
and by every process. Every answer is committed to the store *before* the
operation returns; the next query is then computed right away, so it is ready
when the person asks for it. While the person watches a question, the next
question for each possible answer is computed and rendered ahead of time
(:mod:`dempref.app.speculation`); the answer adopts its outcome, which is
exactly what computing it then would give. A session ends when its budget is
spent, its query set is exhausted, the stopping rule says so, or the person
stops.

A session whose query set grows in stages (:mod:`dempref.app.resources`) moves
to the last stage built whenever a new question is chosen (on demand or ahead
of time), by replaying its log over that stage
(:meth:`~dempref.app.replay.SessionLog.learner_at`); the question and its
answer record the stage they came from.
"""

from __future__ import annotations

import sqlite3
import time
from collections.abc import Callable
from typing import Any

from dempref.app.errors import BadRequest, Conflict
from dempref.app.explain import explain
from dempref.app.players import Players
from dempref.app.replay import Live, SessionLog, count, fork, next_query, update
from dempref.app.resources import Resources
from dempref.app.results import Results
from dempref.app.speculation import Outcome, Round, Speculator
from dempref.app.store import Store
from dempref.core.choice import ChoiceModel
from dempref.core.search import Selection
from dempref.errors import InputError
from dempref.learner import Learner


class Questions:
    """Chooses, serves and takes the answers of a session's questions.

    Args:
        store: the database (events and the pending query).
        resources: domains and query sets.
        log: the sessions in memory.
        players: the media service (a query's options are rendered once chosen).
        speculator: the work ahead of time.
        results: a finished session's result is computed ahead of time.
        selection_threads: threads one query selection may use when someone waits.
    """

    def __init__(
        self,
        store: Store,
        resources: Resources,
        log: SessionLog,
        players: Players,
        speculator: Speculator,
        results: Results,
        *,
        selection_threads: int | None,
    ) -> None:
        self.store = store
        self.resources = resources
        self.log = log
        self.players = players
        self.speculator = speculator
        self.results = results
        self.selection_threads = selection_threads

    # ----- the open question -------------------------------------------------------------
    def query_ready(self, session_id: str) -> bool:
        """Whether :meth:`query` is cheap now: the session is in memory and its open
        question is chosen (or it is finished)."""
        live = self.log.cached(session_id)
        if live is None:
            return False
        if live.done_reason is not None:
            return True
        pending = self.store.pending(session_id)
        return pending is not None and pending.get("seq") == live.n_events

    def query(self, session_id: str) -> dict[str, Any]:
        """The pending query (chosen now if there is none), or ``{"done": True, "reason"}``."""
        live = self.log.live(session_id)
        with live.lock:
            self.log.refresh(live)
            if live.done_reason is None:
                pending = self.store.pending(session_id)
                if pending is None or pending.get("seq") != live.n_events:
                    pending = self._choose(live)
                elif not self.speculator.watching(session_id, live.n_events):
                    self.speculate(live, pending)  # e.g. after a restart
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
            learner, selection, reason, stage = ahead
            if learner is not None:  # it moved to a later stage
                learner.n_threads = self.selection_threads
                live.learner, live.stage = learner, stage
        else:
            self.log.upgrade(live)
            selection, reason = next_query(live.learner, live.rules, live.n_answers, live.n_events)
        return self._settle(live, selection, reason)

    def _settle(
        self, live: Live, selection: Selection | None, reason: str | None
    ) -> dict[str, Any] | None:
        """Store ``selection`` as the pending query and start its renders, or finish."""
        if reason is not None:
            self.store.set_done(live.id, reason)
            self.log.refresh(live)  # the first reason stored stays, from whichever process
            self.results.warm(live.id)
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
        if live.config.get("stages"):
            pending["stage"] = live.stage  # the set it came from, for the replay
        query_id = f"q{live.n_events + 1}-{selection.index}"
        self.store.set_pending(live.id, query_id, pending)
        # Serve what is stored: the first query chosen for this position, by any process.
        stored = self.store.pending(live.id)
        if stored is not None and stored.get("seq") == live.n_events:
            pending = stored
        else:  # the session moved on meanwhile; the caller refreshes and asks again
            pending["query_id"], pending["created"] = query_id, time.time()
        self.players.show(live.id, live.config, [f"t{option}" for option in pending["options"]])
        self.speculate(live, pending)
        return pending

    def _describe_query(self, live: Live, pending: dict[str, Any]) -> dict[str, Any]:
        config = live.config
        features = live.learner.query_set.query(pending["index"])
        names = self.resources.feature_names(config)
        scale = self.resources.feature_scale(config)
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
            "answers": live.learner.choice.answer_values(len(features)),
            "explanation": explain(
                config["domain"],
                names,
                features,
                scale,
                notable=[self.players.notable(live.id, f"t{o}") for o in pending["options"]],
                weights=live.learner.samples.mean_direction()
                if live.learner.reward.spec.linear_in_features
                else None,
            ),
            "progress": {
                "number": pending["number"],
                "max_queries": int(live.rules["max_queries"]),
                "acquisition": config["acquisition"],
                "value": pending["value"],
                "cost": pending["cost"],
                "objective": pending["objective"],
                "first_value": live.first_value
                if live.first_value is not None
                else pending["value"],
                "stops_by_itself": bool(
                    live.learner.strategy.supports_stopping
                    and config["cost"] > 0
                    and live.rules.get("stopping", True)
                ),
                "candidates": self.resources.candidates(
                    live.config, live.stage, len(live.learner.query_set)
                ),
            },
        }

    # ----- ahead of time -------------------------------------------------------------------
    def speculate(self, live: Live, pending: dict[str, Any] | None) -> None:
        """Compute and render, in the background, what each answer to ``pending`` leads to
        (``None``: the first question). Call with ``live.lock`` held."""
        if not self.speculator.enabled or live.done_reason is not None:
            return
        # the rules: the config and its changes
        config, base, stage = live.rules, fork(live.learner), live.stage
        n_answers, n_events = live.n_answers, live.n_events
        session_id, store, log, resources = live.id, self.store, self.log, self.resources

        def keys(learner: Learner, selection: Selection | None, reason: str | None) -> list[str]:
            if selection is None or reason is not None:
                return []
            return [f"t{o}" for o in learner.query_set.options(selection.index)]

        def moved(extra: list[tuple[int, str, dict[str, Any]]], threads: int | None) -> Any:
            """The learner over the last stage built, if that is a later one (the log and
            ``extra`` replayed there), else None."""
            ready = resources.ready_stage(config)
            if ready <= stage:
                return None, stage
            events = [(e.seq, e.kind, e.payload) for e in store.events(session_id)]
            events = [e for e in events if e[0] <= n_events] + extra
            return log.learner_at(config, ready, events, n_threads=threads), ready

        if pending is None:

            def first(outcome: Outcome, on_request: bool) -> tuple[Any, ...]:
                threads = self.selection_threads if on_request else 1
                learner, now = moved([], threads)
                chosen = learner if learner is not None else fork(base, threads)
                selection, reason = next_query(chosen, config, n_answers, n_events)
                outcome.keys = keys(chosen, selection, reason)
                return learner, selection, reason, now

            self.speculator.submit(Round(live.id, n_events, None, [Outcome(None)], first))
            return

        index = int(pending["index"])

        def after(outcome: Outcome, on_request: bool) -> tuple[Any, ...]:
            threads = self.selection_threads if on_request else 1
            answered = (n_events + 1, "answer", {"index": index, "answer": outcome.answer})
            learner, now = moved([answered], threads)
            if learner is None:
                learner = fork(base, threads)
                update(learner, config, n_events + 1, index, outcome.answer)
            selection, reason = next_query(learner, config, n_answers + 1, n_events + 1)
            outcome.keys = keys(learner, selection, reason)
            return learner, selection, reason, now

        # Likeliest answer first: its mean probability under the belief samples.
        probabilities = base.answer_probabilities(index)
        answers = range(base.choice.n_answers(len(base.query_set.query(index))))
        outcomes = [Outcome(a, float(probabilities[a])) for a in answers]
        self.speculator.submit(Round(live.id, n_events, index, outcomes, after))

    # ----- answers ---------------------------------------------------------------------------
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
        live = self.log.live(session_id)
        with live.lock:
            self.log.refresh(live)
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
            code = answer_code(live.learner.choice, answer)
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
            if "stage" in pending:
                payload["stage"] = pending["stage"]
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
                self.log.refresh(live)
                if live.done_reason is not None:
                    raise Conflict(
                        f"the session is finished ({live.done_reason}); nothing changed."
                    ) from None
                raise Conflict(
                    f"query {query_id!r} was already answered; nothing changed."
                ) from None
            ahead = self.speculator.claim(live.id, live.n_events, int(pending["index"]), code)
            if ahead is not None:
                learner, selection, reason, live.stage = ahead
                learner.n_threads = self.selection_threads
                live.learner = learner
                count(live, seq, "answer", payload)
            else:
                self.log.apply(live, seq, "answer", payload)
                self.log.upgrade(live)
                selection, reason = next_query(
                    live.learner, live.rules, live.n_answers, live.n_events
                )
            self._settle(live, selection, reason)
        return {"n_answers": live.n_answers, "done": live.done_reason is not None}

    def more(self, session_id: str, n_questions: int) -> None:
        """The person asks for ``n_questions`` more after the session ended: the request
        and why the session had ended are committed to the log, and the session asks
        again (without the stopping rule, up to that many more answers)."""
        live = self.log.live(session_id)
        with live.lock:
            self.log.refresh(live)
            if live.done_reason is None:
                raise Conflict("the session is still asking questions; answer the open one.")
            if live.done_reason == "exhausted":
                raise Conflict("every candidate question was asked; there is none left to ask.")
            seq = live.n_events + 1
            payload = {"more": int(n_questions), "n_answers": live.n_answers}
            try:
                self.store.ask_more(session_id, payload, expect_seq=seq)
            except sqlite3.IntegrityError:  # another request (or process) changed it first
                self.log.refresh(live)
                raise Conflict(
                    "the session changed meanwhile (another window or server); reload it."
                ) from None
            self.speculator.drop(session_id)
            self.log.refresh(live)  # replays the event: the new rules, done_reason cleared

    def stop(self, session_id: str) -> None:
        """The person stops: the session is finished."""
        live = self.log.live(session_id)
        with live.lock:
            self.log.refresh(live)
            if live.done_reason is None:
                self.store.set_done(session_id, "user")
                self.log.refresh(live)
                self.speculator.drop(session_id)
                self.results.warm(session_id)


def answer_code(choice: ChoiceModel, answer: int | str) -> int:
    """The stored code of an answer to a two-option query, as the choice model encodes it:
    0 (A), 1 (B) or its About Equal answer (:data:`~dempref.core.choice.ABOUT_EQUAL`)."""
    if answer == "about_equal" and choice.about_equal is None:
        raise BadRequest("'about_equal' is only an answer to weak queries.")
    try:
        return choice.encode_answer(answer, 2)
    except InputError:
        raise BadRequest(
            f"`answer` must be 0 (A), 1 (B) or 'about_equal'; got {answer!r}."
        ) from None
