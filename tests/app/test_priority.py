"""Answers first: background work waits while foreground work is in flight."""

import os
import threading

import pytest

from dempref.app.priority import BACKGROUND_NICE, Priority, lower_this_thread
from dempref.app.sessions import SessionManager
from dempref.app.store import Store


def test_background_waits_for_every_foreground_operation_to_finish():
    priority = Priority()
    assert priority.wait_quiet(timeout=0)
    first, second = threading.Event(), threading.Event()
    entered = [threading.Event(), threading.Event()]

    def foreground(release, inside):
        with priority.foreground():
            inside.set()
            release.wait(5)

    workers = [
        threading.Thread(target=foreground, args=(release, inside))
        for release, inside in zip((first, second), entered, strict=True)
    ]
    for worker in workers:
        worker.start()
    assert all(inside.wait(5) for inside in entered)
    assert priority.active == 2 and not priority.wait_quiet(timeout=0.1)
    first.set()
    workers[0].join(5)
    assert priority.active == 1 and not priority.wait_quiet(timeout=0.1)
    second.set()
    assert priority.wait_quiet(timeout=5)
    workers[1].join(5)
    assert priority.active == 0


def test_a_background_thread_is_held_at_the_gate_until_the_last_foreground_ends():
    """``n_held`` / ``wait_held`` say when background work has reached :meth:`wait_quiet`
    and is blocked there (what the tests of the speculator wait on)."""
    priority = Priority()
    passed = threading.Event()

    def background():
        priority.wait_quiet()
        passed.set()

    with priority.foreground():
        assert priority.n_held == 0 and not priority.wait_held(timeout=0)
        with priority.foreground():
            waiter = threading.Thread(target=background)
            waiter.start()
            assert priority.wait_held(1, timeout=5)
        assert priority.n_held == 1 and not passed.is_set()  # one foreground still runs
    assert passed.wait(5)
    waiter.join(5)
    assert priority.n_held == 0
    priority.wait_quiet()  # nothing in flight: it does not count as held
    assert priority.n_held == 0


def test_a_failing_foreground_operation_still_counts_out():
    priority = Priority()
    with pytest.raises(RuntimeError), priority.foreground():
        raise RuntimeError("the answer could not be stored")
    assert priority.active == 0 and priority.wait_quiet(timeout=0)


@pytest.mark.skipif(os.uname().sysname != "Linux", reason="per-thread niceness is Linux's")
def test_only_the_background_thread_is_lowered():
    before = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    seen = {}

    def background():
        lower_this_thread()
        seen["nice"] = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    worker = threading.Thread(target=background)
    worker.start()
    worker.join(5)
    assert seen["nice"] == BACKGROUND_NICE
    assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == before


def test_work_ahead_waits_while_an_answer_is_in_flight(tmp_path):
    """A session's speculative next questions (dempref.app.speculation) start only once
    no answer, query or demonstration is in flight."""
    manager = SessionManager(Store(tmp_path / "app.sqlite"), n_queries=300)
    try:
        with manager.priority.foreground():  # an answer being processed
            manager.create({"domain": "lds", "cost": 0.0})
            assert manager.priority.wait_held(1, timeout=30)  # at the gate where it would start
            assert manager.speculator.n_waiting == 1  # the first question, not started
        assert manager.speculator.wait_idle(30)
    finally:
        manager.close()
        manager.store.close()


def test_quiet_for_counts_from_the_end_of_the_last_foreground_operation(monkeypatch):
    from dempref.app import priority as module

    now = [100.0]
    monkeypatch.setattr(module.time, "monotonic", lambda: now[0])
    priority = Priority()
    assert priority.quiet_for() == float("inf")  # nobody came yet
    with priority.foreground():
        now[0] = 103.0
        assert priority.quiet_for() == 0.0  # one is in flight
    now[0] = 103.5
    assert priority.quiet_for() == pytest.approx(0.5)


def test_the_background_thread_pauses_only_after_a_recent_request(monkeypatch):
    """The calm rule waits out what is left of CALM since the last request, and nothing
    when there was none for that long (the steps of a round then follow at once)."""
    from dempref.app import speculation

    slept = []
    monkeypatch.setattr(speculation.time, "sleep", slept.append)
    priority = Priority()
    speculator = speculation.Speculator(priority, lambda *a: None, lambda *a: None)
    speculator._wait_calm()
    assert slept == []  # no request ever: no pause
    with priority.foreground():
        pass
    speculator._wait_calm()
    assert len(slept) == 1 and 0 < slept[0] <= speculation.CALM
    monkeypatch.setattr(priority, "quiet_for", lambda: speculation.CALM + 1.0)
    speculator._wait_calm()
    assert len(slept) == 1
