"""How a learner picks its next query: maximize an acquisition, or draw one at random.

A strategy has one job, ``select``: given the query source and the belief, return the
next :class:`~dempref.core.objective.Selection`. :class:`Maximize` binds an
:class:`~dempref.core.objective.Objective` (acquisition minus cost) and lets the source find
its best query; :class:`RandomQuery`, the baseline, asks the source for a uniform pick
and needs no belief. A learner is configured by a strategy's name: an acquisition of
:data:`~dempref.core.acquisition.ACQUISITIONS`, or ``"random"``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

from dempref.core.acquisition import ACQUISITIONS, Acquisition
from dempref.core.objective import Objective, Selection
from dempref.core.stopping import CostFunction
from dempref.util._checks import check_choice
from dempref.util.registry import LiveNames

RANDOM = "random"
"""The name of the random baseline."""


def strategy_names() -> tuple[str, ...]:
    """Every name a learner's ``acquisition`` may take now: the registered acquisitions
    (:data:`~dempref.core.acquisition.ACQUISITIONS`, plugins included), then ``"random"``."""
    return (*ACQUISITIONS, RANDOM)


STRATEGY_NAMES = LiveNames(strategy_names)
"""Every name a learner's ``acquisition`` may take (a live view of :func:`strategy_names`:
an acquisition registered after import is in it)."""


@dataclass(frozen=True)
class Maximize:
    """Ask the query maximizing ``acquisition - cost`` under the belief."""

    acquisition: Acquisition

    @property
    def name(self) -> str:
        return self.acquisition.name

    @property
    def supports_stopping(self) -> bool:
        """Whether the optimal-stopping rule holds (information gain)."""
        return self.acquisition.supports_stopping

    def select(
        self,
        source: Any,
        samples: Any,
        choice: Any,
        *,
        cost: CostFunction | None,
        exclude: Sequence[int],
        rng: Any,
        n_threads: int | None = None,
    ) -> Selection:
        objective = self.objective(samples, choice, cost, rng)
        return source.select(objective, exclude=exclude, rng=rng, n_threads=n_threads)

    def objective(
        self, samples: Any, choice: Any, cost: CostFunction | None, rng: Any
    ) -> Objective:
        """The bound objective of one selection."""
        return Objective(samples, choice, self.acquisition, cost, rng=rng)


@dataclass(frozen=True)
class RandomQuery:
    """Ask a query drawn uniformly by the source (the random baseline; value 0)."""

    name: ClassVar[str] = RANDOM
    supports_stopping: ClassVar[bool] = False

    def select(
        self,
        source: Any,
        samples: Any,
        choice: Any,
        *,
        cost: CostFunction | None,
        exclude: Sequence[int],
        rng: Any,
        n_threads: int | None = None,
    ) -> Selection:
        return source.select_random(cost, exclude=exclude, rng=rng)


Strategy = Maximize | RandomQuery


def query_strategy(acquisition: str | Acquisition) -> Strategy:
    """The strategy of a name (an acquisition of the registry, or ``"random"``), or of an
    :class:`~dempref.core.acquisition.Acquisition`."""
    if isinstance(acquisition, Acquisition):
        return Maximize(acquisition)
    if acquisition == RANDOM:
        return RandomQuery()
    check_choice("acquisition", acquisition, STRATEGY_NAMES)
    return Maximize(ACQUISITIONS[acquisition])
