"""Work of the result page done once in the background, with its progress.

A :class:`Job` holds the future of one piece of work (the robot's choice optimized
over the controls, the figures of what a session learned) and its progress: the
count of ``budget`` done, which :class:`Counted` keeps for an optimizer by counting
the rollouts it asks a domain for.
"""

from __future__ import annotations

from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any


@dataclass
class Job:
    """Work done once in the background: its future, and its progress as a count of
    ``budget`` (an optimizer's rollouts)."""

    budget: int
    rollouts: int = 0
    future: Future = field(default_factory=Future)

    @property
    def fraction(self) -> float:
        return min(1.0, self.rollouts / self.budget) if self.budget else 0.0


class Counted:
    """A domain whose ``batch_features`` counts its rollouts (the optimizer's progress)."""

    def __init__(self, domain: Any, job: Job) -> None:
        self._domain, self._job = domain, job

    def batch_features(self, params: Any) -> Any:
        features = self._domain.batch_features(params)
        self._job.rollouts += len(features)
        return features

    def __getattr__(self, name: str) -> Any:
        return getattr(self._domain, name)
