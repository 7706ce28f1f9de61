r"""The linear reward ``R(xi) = w . Phi(xi)`` with ``||w|| <= 1``: the paper's, and the default.

The belief is over ``w`` itself (:class:`~dempref.core.belief.Belief`, Metropolis–Hastings on
the unit ball), so its samples are the linear weights and the trajectory features are
the belief's inputs unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from dempref.core.belief import (
    DEMO_LIKELIHOODS,
    LEARNABLE,
    Belief,
    BeliefSamples,
    SamplerSettings,
    largest_divisor,
)
from dempref.core.choice import ChoiceModel
from dempref.core.stopping import COSTS

MAX_CHAINS = 100
"""Most sampler chains of the linear reward: ``n_chains`` defaults to the largest divisor
of ``n_samples`` up to this."""

LINEAR_SAMPLER = SamplerSettings()
"""The linear reward's Metropolis–Hastings defaults (``burn_in``, ``thin``)."""


@dataclass(frozen=True)
class LinearReward:
    """The linear reward ``w . Phi`` on the unit ball (no settings)."""

    name: ClassVar[str] = "linear"
    title: ClassVar[str] = "the linear reward"
    linear_in_features: ClassVar[bool] = True
    learnable: ClassVar[tuple[str, ...]] = LEARNABLE
    demo_likelihoods: ClassVar[tuple[str, ...]] = DEMO_LIKELIHOODS
    costs: ClassVar[tuple[str, ...]] = tuple(COSTS)
    refused_batch_methods: ClassVar[tuple[str, ...]] = ()
    continuous_queries: ClassVar[bool] = True
    spec_fields: ClassVar[tuple[str, ...]] = ()
    sampler_defaults: ClassVar[SamplerSettings] = LINEAR_SAMPLER
    refusals: ClassVar[dict[str, str]] = {}  # it takes every setting

    @classmethod
    def from_spec(cls, spec: Any) -> LinearReward:
        """The linear reward (a specification has no settings for it)."""
        return cls()

    def spec_values(self) -> dict[str, Any]:
        """The specification fields that describe it: none."""
        return {}

    @classmethod
    def default_chains(cls, n_samples: int) -> int:
        """The largest divisor of ``n_samples`` up to :data:`MAX_CHAINS`."""
        return largest_divisor(n_samples, MAX_CHAINS)

    def bind(self, source: Any) -> BoundLinearReward:
        """This reward on ``source`` (anything with the feature dimension ``d``; a query
        source for the search)."""
        return BoundLinearReward(self, source)

    def to_dict(self) -> dict[str, Any]:
        """No settings: ``{}``."""
        return {}

    def describe(self) -> str:
        """``"linear reward w . Phi"``."""
        return "linear reward w . Phi"


@dataclass(frozen=True, eq=False)
class BoundLinearReward:
    """The linear reward on a query source: the identity map and the unit-ball belief.

    Attributes:
        spec: the description.
        source: the query source, searched as it is.
    """

    spec: LinearReward
    source: Any

    @property
    def d(self) -> int:
        """The feature dimension ``d``."""
        return int(self.source.d)

    @property
    def sampler(self) -> SamplerSettings:
        """Metropolis–Hastings defaults (:data:`LINEAR_SAMPLER`)."""
        return LINEAR_SAMPLER

    def map(self, features: Any) -> Any:
        """The features themselves."""
        return features

    def belief(self, choice: ChoiceModel, **options: Any) -> Belief:
        """The prior belief over ``w`` on the unit ball."""
        return Belief(self.d, choice, **options)

    def linear_weights(
        self, samples: BeliefSamples | np.ndarray, trajectories: Any = None
    ) -> BeliefSamples | np.ndarray:
        """The samples themselves: they are weights on ``Phi``."""
        return samples

    def rewards(self, samples: BeliefSamples | np.ndarray, features: Any) -> np.ndarray:
        """Rewards ``(M, N)`` of trajectories ``(N, d)`` (``(M,)`` of one ``(d,)``) under
        each sample of ``w``."""
        weights = getattr(samples, "weights", samples)
        return np.asarray(weights) @ np.asarray(features).T
