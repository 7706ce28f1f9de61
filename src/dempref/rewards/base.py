r"""The reward protocol, and the one place a belief is built from a reward.

A reward model has two stages:

- :class:`Reward`, a plain, JSON-ready description (the linear reward has no settings;
  a GP reward has its kernel, lengthscale, ...). Its class declares what the reward can
  take, so that a learner specification, the CLI and the app ask it rather than its name.
- :class:`BoundReward`, the description fitted to a query source by
  :meth:`Reward.bind`: the map from trajectory features ``Phi`` ``(..., d)`` to the
  belief's inputs ``(..., D)``, the query source the search scans (in those inputs), the
  prior belief and its sampler settings, and the linear weights ``(M, d)`` its samples
  stand for (:meth:`BoundReward.linear_weights`), which the alignment metric and the
  estimate read.

The reward of a trajectory is linear in the belief's weights either way,
``R(xi) = w . m(Phi(xi))`` with the reward's map ``m`` (the identity for the linear
reward), so the choice models, acquisitions, query search and stopping apply unchanged.

:func:`make_belief` builds the belief of a bound reward from a choice model,
demonstrations and answers, all given in ``Phi``, with the settings of
:class:`BeliefOptions`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass, replace
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from dempref.core.belief import (
    BETA_DEMO_MAX,
    DEMO_LIKELIHOODS,
    NORMALIZED_LIKELIHOODS,
    Belief,
    BeliefSamples,
    SamplerSettings,
)
from dempref.core.choice import ChoiceModel
from dempref.core.metrics import alignment
from dempref.errors import InputError

NORMALIZER_SEED = 0
"""Seed of the draw of the trajectories a demonstration is compared with, from the
reward's query source (so that it does not depend on the learner's randomness)."""

DEFAULT_NORMALIZER_SIZE = 1_000
"""Trajectories a demonstration is compared with in the normalized likelihood.

Measured on Driver (one optimized demonstration, beta_D = 5, 8 users): alignment before
any query 0.74 / 0.72 / 0.73 / 0.74 with 300 / 1,000 / 5,000 / 20,000 trajectories,
while a belief update costs about 3x / 7x that of no demonstration with 1,000 / 5,000.
"""

FIT_SIZE = 1_000
"""Trajectories of the query source on which the samples of a reward that is not linear in
the features are fitted linearly (:func:`dempref.core.metrics.linear_fits`) for the alignment
metric and the estimate, drawn with seed :data:`NORMALIZER_SEED`."""


@dataclass(frozen=True)
class BeliefOptions:
    """The settings of a belief that a learner specification gives: the keywords of
    :func:`make_belief` besides the reward, the choice model and the data.

    Attributes:
        demo_likelihood: ``"inclusive"``, ``"normalized"`` or ``"paper"``.
        beta_demo: rationality of demonstrations; ``None``: the likelihood's default.
        demo_normalizer_size: trajectories of the source a demonstration is compared with
            when no ``demo_normalizer`` is given.
        learn: human-model parameters sampled with the weights.
        delta_max, beta_max, beta_demo_max: upper ends of their uniform priors; ``None``
            (``delta_max``, ``beta_max``): the bound the choice model declares.
    """

    demo_likelihood: str = DEMO_LIKELIHOODS[0]
    beta_demo: float | None = None
    demo_normalizer_size: int = DEFAULT_NORMALIZER_SIZE
    learn: tuple[str, ...] = ()
    delta_max: float | None = None
    beta_max: float | None = None
    beta_demo_max: float = BETA_DEMO_MAX

    def keywords(self) -> dict[str, Any]:
        """The options as keywords of :func:`make_belief`."""
        return asdict(self)


@runtime_checkable
class BoundReward(Protocol):
    """A reward fitted to a query source: what a learner uses.

    Attributes:
        spec: the description it was bound from.
        d: ``D``, the dimension of the belief's weights.
        source: the query source in the reward's inputs (what the search scans).
        sampler: the default settings of the belief's sampler.
    """

    spec: Reward
    source: Any

    @property
    def d(self) -> int: ...

    @property
    def sampler(self) -> SamplerSettings: ...

    def map(self, features: Any) -> np.ndarray:
        """The belief's inputs ``(..., D)`` of trajectory features ``(..., d)``."""
        ...

    def belief(self, choice: ChoiceModel, **options: Any) -> Belief:
        """The prior belief (``options`` as for :class:`~dempref.core.belief.Belief`, given in
        the reward's inputs)."""
        ...

    def rewards(self, samples: BeliefSamples | np.ndarray, features: Any) -> np.ndarray:
        """Rewards ``(M, N)`` of trajectories ``(N, d)`` under each belief sample."""
        ...

    def linear_weights(
        self, samples: BeliefSamples | np.ndarray, trajectories: Any = None
    ) -> BeliefSamples | np.ndarray:
        """The weights ``(M, d)`` on ``Phi`` that belief samples ``(M, D)`` stand for:
        the samples themselves for a linear reward; otherwise each sample's linear fit
        over ``trajectories`` ``(N, d)`` (default: some of the source's)."""
        ...


@runtime_checkable
class Reward(Protocol):
    """A reward model: a description and what its class can take.

    Class attributes (capabilities):
        name: its name in :data:`dempref.rewards.REWARDS`.
        title: how a sentence names it (``"a GP reward"``).
        linear_in_features: its belief's samples are weights on ``Phi`` (one per
            feature), so they can be plotted, explained per feature and optimized
            directly; otherwise they are the weights of another map and
            :meth:`BoundReward.linear_weights` fits them.
        learnable: human-model parameters its belief can sample with the weights.
        demo_likelihoods: demonstration likelihoods it can take.
        costs: query cost kinds it can take.
        refused_batch_methods: batch methods it refuses (e.g. one intractable in ``D``).
        continuous_queries: its search can optimize a query's controls (the search
            sees ``Phi``), rather than only scan a discrete set.
        spec_fields: the :class:`~dempref.learner_spec.LearnerSpec` fields that only it
            reads.
        sampler_defaults: its sampler's defaults for ``burn_in`` and ``thin``.
        refusals: why it refuses what the capabilities above leave out, by capability
            (a clause for the message that refuses a setting; a generic one if missing).

    A reward may also have ``spec_values()``: the specification fields that describe it
    (the inverse of :meth:`from_spec`), so that a learner given the reward object can
    record it in its specification; without it the object is kept as it is.
    """

    name: ClassVar[str]
    title: ClassVar[str]
    linear_in_features: ClassVar[bool]
    learnable: ClassVar[tuple[str, ...]]
    demo_likelihoods: ClassVar[tuple[str, ...]]
    costs: ClassVar[tuple[str, ...]]
    refused_batch_methods: ClassVar[tuple[str, ...]]
    continuous_queries: ClassVar[bool]
    spec_fields: ClassVar[tuple[str, ...]]
    sampler_defaults: ClassVar[SamplerSettings]
    refusals: ClassVar[dict[str, str]]

    @classmethod
    def from_spec(cls, spec: Any) -> Reward:
        """The reward a :class:`~dempref.learner_spec.LearnerSpec` describes."""
        ...

    @classmethod
    def default_chains(cls, n_samples: int) -> int:
        """The sampler's chains for ``n_samples`` samples when none are given."""
        ...

    def bind(self, source: Any) -> BoundReward:
        """This reward fitted to a query source."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """The description's settings as JSON-ready data."""
        ...

    def describe(self) -> str:
        """One line for a person: the reward and its settings."""
        ...


def reward_alignment(
    reward: BoundReward, true_weights: Any, samples: BeliefSamples | np.ndarray
) -> float:
    """Alignment (:func:`dempref.core.metrics.alignment`) of ``true_weights`` ``(d,)`` with the
    linear weights that ``samples`` of ``reward``'s belief stand for."""
    return alignment(true_weights, reward.linear_weights(samples))


def make_belief(
    reward: BoundReward,
    choice: ChoiceModel,
    *,
    demonstrations: Any = None,
    demo_normalizer: Any = None,
    demo_normalizer_size: int = DEFAULT_NORMALIZER_SIZE,
    answers: Iterable[tuple[Any, int]] = (),
    **options: Any,
) -> Belief:
    """The belief of ``reward`` under ``choice``, conditioned on demonstrations and answers.

    Every feature array is given in ``Phi`` and seen through the reward's map.

    Args:
        reward: the bound reward.
        choice: the model of the answers.
        demonstrations: ``(L, d)`` features of demonstrations.
        demo_normalizer: ``(N, d)`` trajectories a demonstration is compared with; when
            it is not given, a normalized likelihood with demonstrations draws
            ``demo_normalizer_size`` of the reward's source (seed :data:`NORMALIZER_SEED`).
        demo_normalizer_size: how many.
        answers: ``(query (K, d), answer)`` pairs, conditioned on in order.
        options: the other settings of :class:`~dempref.core.belief.Belief` (``beta_demo``,
            ``demo_likelihood``, ``learn``, ``delta_max``, ``beta_max``, ``beta_demo_max``).

    Raises:
        InputError: a normalized likelihood with demonstrations and no trajectories to
            compare them with.
    """
    normalizer = None if demo_normalizer is None else reward.map(demo_normalizer)
    belief = reward.belief(choice, demo_normalizer=normalizer, **options)
    if demonstrations is not None and np.size(demonstrations):
        belief = with_normalizer(belief, reward, demo_normalizer_size).with_demonstrations(
            reward.map(demonstrations)
        )
    for query, answer in answers:
        belief = belief.with_answer(reward.map(query), int(answer))
    return belief


def with_normalizer(belief: Belief, reward: BoundReward, size: int) -> Belief:
    """``belief`` with the trajectories a demonstration is compared with: unchanged when
    it has them or needs none, else ``size`` trajectories of the reward's source (seed
    :data:`NORMALIZER_SEED`)."""
    if belief.demo_likelihood not in NORMALIZED_LIKELIHOODS or belief.demo_normalizer is not None:
        return belief
    reference = reward.source.reference_trajectories(size, rng=NORMALIZER_SEED)
    if not len(reference):
        raise InputError(
            "the normalized demonstration likelihood needs trajectories to compare a "
            "demonstration with, and this query source has none; pass `demo_normalizer` "
            "(N, d) or demo_likelihood='paper'."
        )
    return replace(belief, demo_normalizer=reference)
