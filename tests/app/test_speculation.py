"""Work ahead of time: exact outcomes, lower priority than people, bounded, claimed by answers."""

import threading

import numpy as np
import pytest

from dempref.app.priority import Priority
from dempref.app.sessions import SessionManager
from dempref.app.speculation import DONE, QUEUED, Outcome, Round, Speculator
from dempref.app.store import Store
from dempref.core.choice import ABOUT_EQUAL


def manager(path, cache_dir, *, prerender):
    return SessionManager(Store(path), n_queries=300, cache_dir=cache_dir, prerender=prerender)


def state_of(m, sid):
    live = m.live(sid)
    return live.learner.samples.weights.copy(), m.store.pending(sid)


@pytest.mark.parametrize("domain", ["driver", "lds"])
def test_adopted_outcomes_are_what_the_answers_would_compute(tmp_path, cache_dir, domain):
    """The same person (same seed, same answers) with and without speculation: every
    question, and every belief, is identical; the answers did adopt outcomes; and the
    event log replays to the same belief after a restart."""
    ahead = manager(tmp_path / "ahead.sqlite", cache_dir, prerender=True)
    plain = manager(tmp_path / "plain.sqlite", cache_dir, prerender=False)
    request = {"domain": domain, "seed": 123, "max_queries": 6, "cost": 0.0}
    try:
        a, _ = ahead.create(request)
        b, _ = plain.create(request)
        for answer in (0, ABOUT_EQUAL, 1, 1, 0):
            qa, qb = ahead.query(a), plain.query(b)
            assert qa["query_id"] == qb["query_id"]
            for oa, ob in zip(qa["options"], qb["options"], strict=True):
                assert (oa["trajectory"], oa["features"]) == (ob["trajectory"], ob["features"])
            assert ahead.speculator.wait_idle(60)  # every outcome of the round computed
            ahead.answer(a, qa["query_id"], "about_equal" if answer == ABOUT_EQUAL else answer)
            plain.answer(b, qb["query_id"], "about_equal" if answer == ABOUT_EQUAL else answer)
            wa, pa = state_of(ahead, a)
            wb, pb = state_of(plain, b)
            np.testing.assert_array_equal(wa, wb)
            assert (pa["index"], pa["value"]) == (pb["index"], pb["value"])
        assert ahead.speculator.adopted >= 5  # the first question and every answer
        assert ahead.live(a).learner.n_threads == plain.live(b).learner.n_threads
        replayed = manager(tmp_path / "ahead.sqlite", cache_dir, prerender=False)
        try:
            np.testing.assert_array_equal(replayed.live(a).learner.samples.weights, wa)
        finally:
            replayed.close()
    finally:
        for m in (ahead, plain):
            m.close()
            m.store.close()


def test_the_outcome_of_the_last_answer_ends_the_session_like_the_answer(tmp_path, cache_dir):
    ahead = manager(tmp_path / "ahead.sqlite", cache_dir, prerender=True)
    try:
        sid, _ = ahead.create({"domain": "driver", "seed": 5, "max_queries": 1})
        query = ahead.query(sid)
        assert ahead.speculator.wait_idle(60)
        assert ahead.answer(sid, query["query_id"], 0) == {"n_answers": 1, "done": True}
        assert ahead.query(sid) == {"done": True, "reason": "budget", "n_answers": 1}
    finally:
        ahead.close()
        ahead.store.close()


# ----- the speculator alone, with stand-in work ------------------------------------------------
class Recorder:
    def __init__(self):
        self.computed, self.rendered, self.cancelled = [], [], []
        self.order = []  # computations (answers) and renders (keys), as they ran
        self.lock = threading.Lock()

    def compute(self, outcome, on_request):
        with self.lock:
            self.computed.append((outcome.answer, threading.current_thread().name))
            self.order.append(outcome.answer)
            self.on_request = on_request
        outcome.keys = [f"t{outcome.answer}"]
        return f"value {outcome.answer}"

    def render(self, session_id, key):
        self.rendered.append((session_id, key))
        with self.lock:
            self.order.append(key)

    def cancel(self, session_id, keys):
        self.cancelled.append((session_id, sorted(keys)))


def make_round(recorder, session="s", seq=1, index=7, probabilities=(0.2, 0.7, 0.1)):
    outcomes = [Outcome(a, p) for a, p in enumerate(probabilities)]
    return Round(session, seq, index, outcomes, recorder.compute)


@pytest.fixture
def speculator():
    recorder = Recorder()
    made = Speculator(Priority(), recorder.render, recorder.cancel)
    made.recorder = recorder
    yield made
    made.close()


def test_each_outcome_likeliest_first_then_its_renders_in_the_background(speculator):
    speculator.submit(make_round(speculator.recorder))
    assert speculator.wait_idle(10)
    rec = speculator.recorder
    assert rec.order == [1, "t1", 0, "t0", 2, "t2"]  # the likeliest is playable first
    assert {name for _, name in rec.computed} == {"dempref-speculation"}
    assert rec.rendered == [("s", "t1"), ("s", "t0"), ("s", "t2")]
    assert speculator.claim("s", 1, 7, 0) == "value 0"
    assert speculator.adopted == 1
    assert rec.cancelled == [("s", ["t1", "t2"])]  # the others' renders, not the chosen one's


def test_background_work_waits_while_a_person_request_runs(speculator):
    with speculator.priority.foreground():
        speculator.submit(make_round(speculator.recorder))
        assert speculator.priority.wait_held(1, timeout=10)  # where the work would start
        assert speculator.recorder.computed == []  # nothing while a request is in progress
        assert speculator.n_waiting == 1
    assert speculator.wait_idle(10)
    assert len(speculator.recorder.computed) == 3


def test_a_claim_before_the_work_started_computes_it_on_the_request(speculator):
    round_ = make_round(speculator.recorder)
    with speculator.priority.foreground():
        speculator.submit(round_)
        assert speculator.claim("s", 1, 7, 2) == "value 2"
        assert speculator.recorder.computed == [(2, threading.current_thread().name)]
        assert speculator.recorder.on_request  # computed as the request would
    assert speculator.wait_idle(10)
    assert [o.state for o in round_.outcomes] == [QUEUED, QUEUED, DONE]  # the rest dropped
    assert speculator.adopted == 0
    assert speculator.claim("s", 1, 7, 2) is None  # claimed once


def test_a_claim_for_another_question_finds_nothing(speculator):
    speculator.submit(make_round(speculator.recorder, seq=1, index=7))
    assert speculator.wait_idle(10)
    assert speculator.claim("s", 2, 7, 0) is None  # the session moved on meanwhile
    assert speculator.claim("s", 1, 8, 0) is None
    assert speculator.claim("other", 1, 7, 0) is None


def test_rounds_are_bounded_and_a_new_question_replaces_the_old(speculator):
    speculator.max_rounds = 2
    rec = speculator.recorder
    with speculator.priority.foreground():
        first = make_round(rec, session="a")
        speculator.submit(first)
        speculator.submit(make_round(rec, session="b"))
        speculator.submit(make_round(rec, session="c"))  # beyond the bound: "a" is dropped
        assert first.cancelled and speculator.n_waiting == 2
        replaced = make_round(rec, session="b", seq=1)
        speculator.submit(make_round(rec, session="b", seq=3))
    assert not replaced.cancelled  # never submitted
    assert speculator.wait_idle(10)
    assert speculator.claim("a", 1, 7, 0) is None
    assert speculator.claim("b", 1, 7, 0) is None  # replaced by its question at seq 3
    assert speculator.claim("b", 3, 7, 0) == "value 0"
    assert speculator.claim("c", 1, 7, 1) == "value 1"


def test_idle_work_runs_step_by_step_only_when_no_round_waits(speculator):
    done = []
    added = threading.Event()  # the first step waits for it: the work is running meanwhile

    def step(k):
        if k == 0:
            added.wait(30)
        done.append(k)

    steps = iter([lambda k=k: step(k) for k in range(3)])
    speculator.add_idle("set", steps)
    speculator.add_idle("set", iter([lambda: done.append("again")]))  # same name: ignored
    added.set()
    assert speculator.wait_idle(30, idle_work=True)
    assert done == [0, 1, 2] and speculator.n_idle == 0
    # A round waiting goes before idle work added with it.
    recorder = speculator.recorder
    speculator.priority_hold = speculator.priority.foreground()
    speculator.priority_hold.__enter__()  # a person's request in flight: nothing starts
    seen = []  # what the round had done when the idle step ran
    speculator.add_idle(
        "more", iter([lambda: seen.append((len(recorder.computed), len(recorder.rendered)))])
    )
    speculator.submit(make_round(recorder))
    speculator.priority_hold.__exit__(None, None, None)
    assert speculator.wait_idle(30, idle_work=True)
    assert seen == [(3, 3)]  # every outcome and render of the round came first
