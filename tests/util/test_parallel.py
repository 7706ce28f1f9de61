"""The executor of generation and the experiments: same results locally in processes, in
order, and on a (stand-in) Ray; errors come through; stopping early stops."""

import operator
import sys
import time
import types

import pytest

from dempref.errors import DependencyNotInstalled
from dempref.util import parallel
from dempref.util.parallel import BACKENDS, n_local_workers, run_tasks

TASKS = [(i, i + 3) for i in range(11)]
EXPECTED = [operator.mul(*task) for task in TASKS]


def by_position(pairs):
    found = {}
    for position, result in pairs:
        assert position not in found  # every task once
        found[position] = result
    return [found[i] for i in range(len(found))]


def test_worker_processes_give_the_results_of_the_tasks_run_in_order():
    in_order = list(run_tasks(operator.mul, TASKS, jobs=1))
    assert in_order == list(enumerate(EXPECTED))  # one worker: here, in order
    assert by_position(run_tasks(operator.mul, TASKS, jobs=2)) == EXPECTED


def test_a_failing_task_raises_its_error_in_the_caller():
    tasks = [(1, 1), (2, 0), (3, 1)]
    with pytest.raises(ZeroDivisionError):
        list(run_tasks(operator.truediv, tasks, jobs=2))
    with pytest.raises(ZeroDivisionError):
        list(run_tasks(operator.truediv, tasks, jobs=1))


def test_closing_early_does_not_wait_for_the_running_tasks():
    results = run_tasks(time.sleep, [(0.0,)] + [(60.0,)] * 3, jobs=2)
    start = time.monotonic()
    assert next(results) == (0, None)
    results.close()  # two 60 s sleeps are running: they are ended, not awaited
    assert time.monotonic() - start < 30


def test_workers_never_outnumber_the_tasks():
    assert n_local_workers(8, 3) == 3
    assert n_local_workers(2, 30) == 2
    assert n_local_workers(None, 10**6) == parallel.available_cpus()
    assert list(run_tasks(operator.mul, [], jobs=4)) == []


def test_backends_are_defined_once():
    from dempref.cli import experiment, sample_queries
    from dempref.experiments import spec
    from dempref.queries import generation

    assert BACKENDS == ("local", "ray")
    for module in (generation, spec, experiment, sample_queries):
        assert module.BACKENDS is BACKENDS


class Ref:
    """A stand-in for Ray's ObjectRef: hashable, computed when fetched."""

    def __init__(self, call):
        self.call = call


class FakeRay(types.ModuleType):
    """Just enough of Ray's task API, run in this process, recording what it is asked."""

    def __init__(self):
        super().__init__("ray")
        self.initialized = False
        self.init_kwargs = None
        self.in_flight = self.most_in_flight = 0
        self.cancelled = []

    def is_initialized(self):
        return self.initialized

    def init(self, **kwargs):
        self.initialized, self.init_kwargs = True, kwargs

    def shutdown(self):
        self.initialized = False

    def remote(self, num_cpus):
        assert num_cpus == 1

        def wrap(function):
            def submit(*args):
                self.in_flight += 1
                self.most_in_flight = max(self.most_in_flight, self.in_flight)
                return Ref(lambda: function(*args))

            return types.SimpleNamespace(remote=submit)

        return wrap

    def wait(self, refs, num_returns):
        assert num_returns == 1
        return refs[-1:], refs[:-1]  # the last submitted finishes first

    def get(self, ref):
        self.in_flight -= 1
        return ref.call()

    def cancel(self, ref, force):
        self.cancelled.append(ref)


@pytest.fixture
def fake_ray(monkeypatch):
    ray = FakeRay()
    monkeypatch.setitem(sys.modules, "ray", ray)
    return ray


def test_ray_gives_the_same_results_with_at_most_jobs_in_flight_then_shuts_down(fake_ray):
    results = by_position(run_tasks(operator.mul, TASKS, backend="ray", jobs=3))
    assert results == EXPECTED
    assert fake_ray.most_in_flight == 3
    assert fake_ray.init_kwargs["num_cpus"] == 3 and not fake_ray.initialized
    by_position(run_tasks(operator.mul, TASKS, backend="ray", address="ray://head:10001"))
    assert fake_ray.init_kwargs["address"] == "ray://head:10001"


def test_ray_stopped_early_cancels_the_rest_and_keeps_a_ray_it_did_not_start(fake_ray):
    fake_ray.initialized = True  # the caller's own Ray
    results = run_tasks(operator.mul, TASKS, backend="ray", jobs=4)
    next(results)
    results.close()
    assert len(fake_ray.cancelled) == 3 and fake_ray.init_kwargs is None  # the 3 in flight
    assert fake_ray.initialized


def test_ray_missing_is_reported_when_called(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray fails
    with pytest.raises(DependencyNotInstalled, match="ray"):
        run_tasks(operator.mul, TASKS, backend="ray")


@pytest.mark.skipif(sys.version_info >= (3, 14), reason="3.14 pools end their own workers")
def test_a_worker_ended_while_sending_a_result_leaves_no_thread_waiting():
    """The state of a pool whose worker was ended halfway through sending a result: the
    manager thread has read a message's length and waits for the rest. Stopping the pool
    must end that thread, or the interpreter waits for it at exit."""
    import os
    import struct
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    executor = ProcessPoolExecutor(1, mp_context=get_context("spawn"))
    running = executor.submit(time.sleep, 60)
    deadline = time.monotonic() + 60
    while not running.running() and time.monotonic() < deadline:
        time.sleep(0.05)
    manager = executor._executor_manager_thread
    writer = executor._result_queue._writer
    os.write(writer.fileno(), struct.pack("!i", 1000) + b"x" * 10)  # 10 of 1,000 bytes
    time.sleep(0.5)  # the manager thread is now blocked in the middle of the message
    parallel._stop_workers(executor)
    manager.join(timeout=20)
    assert not manager.is_alive()
