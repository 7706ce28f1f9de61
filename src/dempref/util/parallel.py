"""Independent tasks in worker processes or on Ray, results yielded as they finish.

Query-set generation (one task per chunk) and the experiments (one task per
run) both use :func:`run_tasks`. A task is a call ``function(*arguments)``
of a module-level function on picklable arguments; the caller gets
``(position, result)`` pairs, ``position`` being the task's place in the
list, and puts the results where they belong, so what it computes does not
depend on the backend, the number of workers or the order in which tasks
finish.

* ``"local"``: a pool of worker processes started with "spawn" (a fresh
  interpreter each, so no simulator, GL context or thread of this process is
  forked into them), at most two tasks per worker in flight, so finished
  results are collected while the others run. With one worker the tasks run
  here, in order.
* ``"ray"``: one Ray task per task, at most ``jobs`` in flight; on a cluster
  (``address``), every node needs the same dempref installed.

Stopping early (an error, Ctrl-C, or the caller closing the iterator) ends
the workers at once, running tasks included.
"""

from __future__ import annotations

import logging
import os
import signal
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from multiprocessing import get_context
from typing import Any

from dempref.errors import DependencyNotInstalled

BACKENDS = ("local", "ray")
"""Where tasks run: worker processes on this machine, or Ray."""


def available_cpus() -> int:
    """CPUs this process may run on (its affinity on Linux, else all of them)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def n_local_workers(jobs: int | None, n_tasks: int) -> int:
    """Worker processes the local backend starts for ``n_tasks``: ``jobs`` (default
    :func:`available_cpus`), never more than the tasks."""
    return min(jobs or available_cpus(), n_tasks)


def import_ray() -> Any:
    """The ``ray`` module, or :class:`DependencyNotInstalled` naming the extra to install."""
    try:
        import ray
    except ImportError:
        raise DependencyNotInstalled("ray", "ray") from None
    return ray


def run_tasks(
    function: Callable[..., Any],
    arguments: Sequence[tuple[Any, ...]],
    *,
    backend: str = "local",
    jobs: int | None = None,
    address: str | None = None,
) -> Iterator[tuple[int, Any]]:
    """Run ``function(*arguments[i])`` for every ``i``; yield ``(i, result)`` as each finishes.

    Args:
        function: a module-level function (workers import it by name).
        arguments: one tuple of picklable arguments per task.
        backend: ``"local"`` or ``"ray"`` (:data:`BACKENDS`); the caller checks it.
        jobs: worker processes (local) or Ray tasks in flight; default all CPUs
            (local: :func:`available_cpus`) or as many as the Ray cluster runs.
        address: a running Ray cluster to join (``backend="ray"``); default
            start a local Ray with ``jobs`` CPUs, or use the one this process is
            already connected to.

    Returns:
        an iterator of ``(position, result)``; tasks finishing together come in
        the order of their positions. A task's exception is raised here.

    Raises:
        DependencyNotInstalled: ``backend="ray"`` without Ray installed.
    """
    tasks = list(arguments)
    if backend == "ray":
        return _run_ray(function, tasks, jobs, address)
    return _run_local(function, tasks, jobs)


def _ignore_sigint() -> None:
    # Ctrl-C reaches the whole process group; the parent alone handles it
    # (it stops the workers), so the workers print no tracebacks.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_local(
    function: Callable[..., Any], tasks: list[tuple[Any, ...]], jobs: int | None
) -> Iterator[tuple[int, Any]]:
    n_workers = n_local_workers(jobs, len(tasks))
    if n_workers <= 1:
        for position, task in enumerate(tasks):
            yield position, function(*task)
        return
    executor = ProcessPoolExecutor(
        n_workers, mp_context=get_context("spawn"), initializer=_ignore_sigint
    )
    finished = False
    try:
        queue = iter(enumerate(tasks))
        pending: dict[Future, int] = {}

        def submit() -> None:
            step = next(queue, None)
            if step is not None:
                pending[executor.submit(function, *step[1])] = step[0]

        for _ in range(2 * n_workers):
            submit()
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for position, future in sorted((pending.pop(f), f) for f in done):
                yield position, future.result()
                submit()
        finished = True
    finally:
        if finished:
            executor.shutdown(wait=True)
        else:  # an error, Ctrl-C or the caller stopped: do not wait for running tasks
            _stop_workers(executor)


def _stop_workers(executor: ProcessPoolExecutor) -> None:
    """Cancel the queued tasks and end the workers now, running tasks included."""
    terminate = getattr(executor, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    # Before 3.14 there is no public way; shutdown() forgets the processes and the
    # result queue, so take them first.
    processes = list((getattr(executor, "_processes", None) or {}).values())
    results = getattr(executor, "_result_queue", None)
    executor.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(timeout=10)
    # A worker ended while it sent a result leaves the pool's manager thread reading the
    # rest of that message for ever (and the interpreter waits for that thread at exit):
    # this process holds the queue's last write end, and closing it ends that read.
    writer = getattr(results, "_writer", None)
    if writer is not None:
        writer.close()


def _run_ray(
    function: Callable[..., Any],
    tasks: list[tuple[Any, ...]],
    jobs: int | None,
    address: str | None,
) -> Iterator[tuple[int, Any]]:
    ray = import_ray()  # here, when called, not when first iterated
    return _ray_results(ray, function, tasks, jobs, address)


def _ray_results(
    ray: Any,
    function: Callable[..., Any],
    tasks: list[tuple[Any, ...]],
    jobs: int | None,
    address: str | None,
) -> Iterator[tuple[int, Any]]:
    if not tasks:
        return
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False)
        else:
            ray.init(
                num_cpus=jobs,
                include_dashboard=False,
                logging_level=logging.WARNING,
                log_to_driver=False,
            )
    try:
        remote = ray.remote(num_cpus=1)(function)
        queue = iter(enumerate(tasks))
        pending: dict[Any, int] = {}

        def submit() -> None:
            step = next(queue, None)
            if step is not None:
                pending[remote.remote(*step[1])] = step[0]

        for _ in range(jobs or len(tasks)):
            submit()
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                yield pending.pop(done[0]), ray.get(done[0])
                submit()
        finally:
            for ref in pending:  # empty unless stopped early
                ray.cancel(ref, force=True)
    finally:
        if started:
            ray.shutdown()
