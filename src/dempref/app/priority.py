"""Answers first: work done ahead of time waits while a person is waiting.

The server does two kinds of work. *Foreground* work is what a person is
waiting for: storing an answer, updating the belief, choosing the next
question. *Background* work is done ahead of time for a person who is still
watching a question (pre-rendering its options' media; speculative choice of
the next question). Background work must never delay foreground work, so:

* foreground work runs inside :meth:`Priority.foreground`, which counts it;
* background work calls :meth:`Priority.wait_quiet` before each piece and
  starts only once no foreground work is in flight (or after a bound, so a
  server that is never quiet still renders eventually);
* background threads lower themselves to the operating system's lowest
  priority (:func:`lower_this_thread`), so that a piece already started
  yields the cores to answers that arrive meanwhile.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
import time
from collections.abc import Iterator

BACKGROUND_NICE = 19
"""The niceness of background threads: the lowest priority."""


class Priority:
    """Counts foreground work in flight; background work waits for a quiet moment."""

    def __init__(self) -> None:
        self._changed = threading.Condition()
        self._active = 0
        self._entered = 0
        self._left: float | None = None  # time.monotonic() when the last one ended
        self._held = 0

    @property
    def active(self) -> int:
        """Foreground operations in flight now."""
        with self._changed:
            return self._active

    @property
    def entered(self) -> int:
        """Foreground operations started so far (one that came and went shows here)."""
        with self._changed:
            return self._entered

    @property
    def n_held(self) -> int:
        """Threads blocked in :meth:`wait_quiet` now: background work held at its gate."""
        with self._changed:
            return self._held

    def wait_held(self, n: int = 1, timeout: float | None = None) -> bool:
        """Block until ``n`` threads are held in :meth:`wait_quiet`; ``False`` if ``timeout``
        s passed first. A test then knows the background work reached the point where it
        would start, and did not."""
        with self._changed:
            return self._changed.wait_for(lambda: self._held >= n, timeout=timeout)

    @contextlib.contextmanager
    def foreground(self) -> Iterator[None]:
        """Mark the enclosed work as foreground (someone is waiting for it)."""
        with self._changed:
            self._active += 1
            self._entered += 1
        try:
            yield
        finally:
            with self._changed:
                self._active -= 1
                if not self._active:
                    self._left = time.monotonic()
                    self._changed.notify_all()

    def quiet_for(self) -> float:
        """Seconds since the last foreground operation ended: 0 while one is in flight,
        infinite before the first."""
        with self._changed:
            if self._active:
                return 0.0
            return math.inf if self._left is None else time.monotonic() - self._left

    def wait_quiet(self, timeout: float | None = None) -> bool:
        """Block until no foreground work is in flight; ``False`` if ``timeout`` s passed first."""
        with self._changed:
            if not self._active:
                return True
            self._held += 1
            self._changed.notify_all()  # for wait_held
            try:
                return self._changed.wait_for(lambda: not self._active, timeout=timeout)
            finally:
                self._held -= 1


def lower_this_thread() -> None:
    """Give the calling thread the lowest scheduling priority, where the system allows.

    On Linux a thread is a task with its own niceness, so this touches no
    other thread; elsewhere (where ``setpriority`` would act on the whole
    process) it does nothing.
    """
    if not hasattr(os, "setpriority") or not os.uname().sysname == "Linux":
        return
    with contextlib.suppress(OSError):
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), BACKGROUND_NICE)
