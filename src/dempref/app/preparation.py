"""The build of a session's query set, as the page shows it: stages and their progress.

A simulator domain's candidates grow in stages (:func:`query_stages`): a first
set of :data:`FIRST_TRAJECTORIES` trajectories (fewer for a domain whose
rollouts are slow, :func:`first_trajectories`) with all their pairs, built in
seconds, then the full set (:mod:`dempref.app.resources` builds them). A
:class:`Preparation` holds each :class:`Stage`'s progress, as the generator
reports it, and the futures that resolve to their sets.
"""

from __future__ import annotations

import time
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

from dempref.errors import DemprefError, InputError

FIRST_TRAJECTORIES = 200
"""Trajectories of a simulator domain's first stage at most: 19,900 candidate pairs,
simulated in about 1 s (Lunar Lander, Tosser) on an idle 2-core machine."""

FIRST_STAGE_SECONDS = 3.0
"""Seconds of simulation a slow domain's first stage is sized for, at its
``Domain.rollout_seconds`` (Fetch: 60 trajectories, 1,770 pairs, in which each two
features still point opposite ways in 35 to 45 % of the pairs)."""

MIN_FIRST_TRAJECTORIES = 40
"""Trajectories of a first stage at least (780 pairs), however slow the rollouts."""


def first_trajectories(rollout_seconds: float | None = None) -> int:
    """Trajectories of a first stage: :data:`FIRST_TRAJECTORIES`, or as many as take
    :data:`FIRST_STAGE_SECONDS` at ``rollout_seconds`` each (at least
    :data:`MIN_FIRST_TRAJECTORIES`)."""
    if rollout_seconds is None:
        return FIRST_TRAJECTORIES
    if not rollout_seconds > 0:
        raise InputError(f"`rollout_seconds` must be positive; got {rollout_seconds!r}.")
    fitting = int(FIRST_STAGE_SECONDS / rollout_seconds)
    return max(MIN_FIRST_TRAJECTORIES, min(FIRST_TRAJECTORIES, fitting))


def query_stages(
    n_queries: int, sim_queries: int, *, rollout_seconds: float | None = None
) -> list[dict[str, int]]:
    """The stages of a simulator domain's candidates: ``{"trajectories", "queries"}`` each.

    The full set has ``2 * sim_queries`` trajectories (as many rollouts as
    ``sim_queries`` independent queries) and at most ``n_queries`` of their pairs;
    the first stage has the first :func:`first_trajectories` of them (by the
    domain's ``rollout_seconds``; fewer when all their pairs would exceed
    ``n_queries``) with all their pairs. There is no second stage when it would
    add no candidate.
    """
    n_full = max(2, 2 * int(sim_queries))
    n_pairs = min(int(n_queries), n_full * (n_full - 1) // 2)
    n_first = min(first_trajectories(rollout_seconds), n_full)
    while n_first > 2 and n_first * (n_first - 1) // 2 > n_pairs:
        n_first -= 1
    first = n_first * (n_first - 1) // 2
    stages = [{"trajectories": n_first, "queries": first}]
    if n_full > n_first and n_pairs > first:
        stages.append({"trajectories": n_full, "queries": n_pairs})
    return stages


@dataclass
class Stage:
    """The build of one stage of a session's query set.

    Attributes:
        n_trajectories: trajectories of the stage (0 for a set of independent queries).
        n_queries: candidate queries of the stage.
        n_done, n_total: progress, in trajectories (a stage) or queries (a set of
            independent queries); 0 until the generator reports.
        started, finished: ``time.monotonic()`` of its start and end (None before).
        error: why the stage failed, in words.
    """

    n_trajectories: int
    n_queries: int
    n_done: int = 0
    n_total: int = 0
    started: float | None = None
    finished: float | None = None
    error: str | None = None
    future: Future = field(default_factory=Future, repr=False)

    def progress(self, n_done: int, n_total: int) -> None:
        self.n_done, self.n_total = n_done, n_total

    @property
    def ready(self) -> bool:
        return self.finished is not None and self.error is None

    def status(self) -> dict[str, Any]:
        """``ready``, ``fraction`` (0-1), ``elapsed`` and ``eta_seconds`` (None until known)."""
        now = self.finished or time.monotonic()
        elapsed = 0.0 if self.started is None else now - self.started
        fraction = self.n_done / self.n_total if self.n_total else 0.0
        eta = None
        if self.finished is None and 0 < fraction < 1:
            eta = elapsed * (1 - fraction) / fraction
        return {
            "trajectories": self.n_trajectories,
            "queries": self.n_queries,
            "ready": self.ready,
            "failed": self.error is not None,
            "error": self.error,
            "n_done": self.n_done,
            "n_total": self.n_total,
            "fraction": 1.0 if self.finished is not None else fraction,
            "elapsed": round(elapsed, 2),
            "eta_seconds": None if eta is None else round(eta, 1),
        }


@dataclass
class Preparation:
    """The build of one session configuration's query set, as the page shows it.

    ``future`` resolves to the first stage's set: a session can start then.

    Attributes:
        domain: the domain (or ``upload:<id>``).
        n_queries: candidate queries of the first stage.
        stages: each stage's build (one for a set built at once).
        started, finished: ``time.monotonic()`` of the start and of the first stage's end.
        error: why the first stage failed, in words.
        reported: whether a caller of :meth:`Resources.prepare` was shown the failure.
    """

    domain: str
    n_queries: int
    stages: list[Stage] = field(default_factory=list)
    started: float = field(default_factory=lambda: time.monotonic())
    finished: float | None = None
    error: str | None = None
    reported: bool = False
    future: Future = field(default_factory=Future, repr=False)

    def __post_init__(self) -> None:
        if not self.stages:
            self.stages = [Stage(0, self.n_queries)]
        self.stages[0].started = self.started

    @property
    def n_done(self) -> int:
        return self.stages[0].n_done

    @property
    def n_total(self) -> int:
        return self.stages[0].n_total

    def progress(self, n_done: int, n_total: int) -> None:
        """Progress of the first stage."""
        self.stages[0].progress(n_done, n_total)

    def fail(self, exc: BaseException) -> None:
        """The first stage failed with ``exc``: say why to whoever waits."""
        self.error = str(exc) if isinstance(exc, DemprefError) else f"{type(exc).__name__}: {exc}"
        self.finished = self.stages[0].finished = time.monotonic()
        self.stages[0].error = self.error
        for stage in self.stages:
            if not stage.future.done():
                stage.future.set_exception(exc)
        if not self.future.done():
            self.future.set_exception(exc)

    def ready_stage(self) -> int:
        """The last stage built (-1 before the first)."""
        ready = [k for k, stage in enumerate(self.stages) if stage.ready]
        return ready[-1] if ready else -1

    def status(self, *, report: bool = False) -> dict[str, Any]:
        """The first stage's ``ready``, ``fraction`` (0-1), ``elapsed`` and ``eta_seconds``
        (None until known), and ``stages``: every stage's, in order (``unit``: what
        ``n_done`` counts, ``"trajectories"`` or ``"queries"``).

        ``report``: the status goes to someone who is shown a failure (then the next
        :meth:`~dempref.app.resources.Resources.prepare` tries again).
        """
        if report and self.error is not None:
            self.reported = True
        first = self.stages[0]
        status = first.status()
        now = self.finished or time.monotonic()
        status.update(
            domain=self.domain,
            n_queries=self.n_queries,
            ready=self.finished is not None and self.error is None,
            failed=self.error is not None,
            error=self.error,
            elapsed=round(now - self.started, 2),
            unit="trajectories" if first.n_trajectories else "queries",
            stages=[stage.status() for stage in self.stages],
            full_ready=self.stages[-1].ready,
        )
        if status["ready"]:
            status.update(fraction=1.0, eta_seconds=None)
        elif status["failed"]:
            status["fraction"] = 0.0
        return status
