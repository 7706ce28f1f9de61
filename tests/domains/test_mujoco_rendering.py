"""MuJoCo rendering from any thread: one GL thread per process, served by priority."""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

pytest.importorskip("mujoco")

from dempref.domains import make  # noqa: E402
from dempref.domains.rendering import (  # noqa: E402
    BACKGROUND,
    FOREGROUND,
    RenderCancelled,
    RenderTicket,
    render_ticket,
)

_mujoco = pytest.importorskip("dempref.domains._mujoco")
SIZE = {"width": 96, "height": 72}


@pytest.fixture(scope="module")
def domains():
    made = {name: make(name) for name in ("tosser", "fetch")}
    yield made
    for domain in made.values():
        domain.close()


@pytest.fixture(scope="module")
def trajectories(domains):
    return {
        name: [domain.rollout(p) for p in domain.sample_params(2, rng=5)]
        for name, domain in domains.items()
    }


def render_or_skip(domain, trajectory, **options):
    try:
        return domain.render(trajectory, **options)
    except _mujoco.RenderingUnavailable as exc:
        pytest.skip(f"no offscreen OpenGL here: {exc}")


def test_tosser_and_fetch_render_from_four_threads_at_once(domains, trajectories):
    """The failure of the app: a context first used on one thread, then used on others.
    Four threads render both domains at once; every frame equals the main thread's."""
    reference = {
        (name, k): render_or_skip(domains[name], trajectory, fps=10, **SIZE)
        for name in domains
        for k, trajectory in enumerate(trajectories[name])
    }
    jobs = [(name, k) for name in domains for k in range(2)]  # 4 renders, one per thread
    start = threading.Barrier(len(jobs))

    def work(job):
        name, k = job
        start.wait()
        return job, domains[name].render(trajectories[name][k], fps=10, **SIZE)

    for _ in range(2):
        with ThreadPoolExecutor(len(jobs)) as pool:
            results = list(pool.map(work, jobs))
        for job, frames in results:
            assert len(frames) == len(reference[job])
            for got, expected in zip(frames, reference[job], strict=True):
                np.testing.assert_array_equal(got, expected)
            assert frames[0].std() > 5  # drawn, not blank


def test_a_thread_renders_after_the_main_thread(domains, trajectories):
    tosser = domains["tosser"]
    first = render_or_skip(tosser, trajectories["tosser"][0], fps=5, **SIZE)
    out = []
    thread = threading.Thread(
        target=lambda: out.append(tosser.render(trajectories["tosser"][0], fps=5, **SIZE))
    )
    thread.start()
    thread.join()
    np.testing.assert_array_equal(out[0][-1], first[-1])


def test_effects_are_switched_per_render(domains, trajectories):
    tosser = domains["tosser"]
    plain = render_or_skip(
        tosser, trajectories["tosser"][0], fps=5, shadows=False, reflections=False, **SIZE
    )
    full = tosser.render(trajectories["tosser"][0], fps=5, **SIZE)
    assert np.abs(plain[0].astype(int) - full[0].astype(int)).max() > 20
    again = tosser.render(
        trajectories["tosser"][0], fps=5, shadows=False, reflections=False, **SIZE
    )
    np.testing.assert_array_equal(again[0], plain[0])


def _held_gl_thread():
    """Occupy the GL thread with a job that waits for the returned event, so that jobs
    queued meanwhile are then served in the scheduler's order."""
    gl = _mujoco._gl()
    gate, started = threading.Event(), threading.Event()

    def hold():
        started.set()
        gate.wait(30)
        yield

    thread = threading.Thread(target=gl.run, args=(hold(),))
    thread.start()
    assert started.wait(30)
    return gl, gate, thread


def _recorder(order, name, n_steps):
    def steps():
        for _ in range(n_steps):
            order.append(name)
            yield
        return name

    return steps()


def test_foreground_jobs_are_served_first_frame_by_frame_and_cancelled_ones_dropped():
    gl, gate, holder = _held_gl_thread()
    order, results, errors = [], {}, {}
    tickets = {
        "background": RenderTicket(BACKGROUND),
        "foreground": RenderTicket(FOREGROUND),
        "cancelled": RenderTicket(BACKGROUND),
        "promoted": RenderTicket(BACKGROUND),
    }

    def submit(name):
        try:
            with render_ticket(tickets[name]):
                results[name] = gl.run(_recorder(order, name, 3))
        except RenderCancelled as exc:
            errors[name] = exc

    threads = []
    for name in ("background", "cancelled", "promoted", "foreground"):
        threads.append(threading.Thread(target=submit, args=(name,)))
        threads[-1].start()
        while len(gl._jobs) < len(threads) + 1:  # queued behind the holder, in this order
            threading.Event().wait(0.01)
    tickets["cancelled"].cancel()
    tickets["promoted"].promote()
    gate.set()
    for thread in [holder, *threads]:
        thread.join(30)
    # Promoted and foreground are foreground now, promoted queued first; then background.
    assert order == ["promoted"] * 3 + ["foreground"] * 3 + ["background"] * 3
    assert results == {name: name for name in ("promoted", "foreground", "background")}
    assert set(errors) == {"cancelled"}


def test_a_background_render_lets_a_foreground_render_pass(domains, trajectories):
    """A long background render in progress delays a foreground render by frames, not by
    the whole background render: the foreground one finishes first."""
    render_or_skip(domains["fetch"], trajectories["fetch"][0], fps=5, **SIZE)
    finished = []
    running = threading.Event()

    def background():
        with render_ticket(RenderTicket(BACKGROUND)):
            running.set()
            domains["tosser"].render(
                trajectories["tosser"][1], fps=100, shadows=False, reflections=False, **SIZE
            )  # 168 frames
        finished.append("background")

    thread = threading.Thread(target=background)
    thread.start()
    running.wait(30)
    threading.Event().wait(0.2)  # the background render is under way
    domains["fetch"].render(trajectories["fetch"][1], fps=5, **SIZE)  # 8 frames
    finished.append("foreground")
    thread.join(120)
    assert finished == ["foreground", "background"]
