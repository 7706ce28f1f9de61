"""The learning loop of DemPref (Algorithm 1) and its history.

Demonstrations initialize the belief; then, repeatedly, the learner selects
the best query, asks it (a simulated user or any callable), and updates the
belief, until the optimal-stopping rule or the budget ends the loop.

:meth:`Learner.from_spec` builds a learner from a
:class:`~dempref.learner_spec.LearnerSpec` (:func:`make_learner` is its other name);
this module imports the specification's, never the reverse.

:meth:`Learner.iterate` is a generator that yields one :class:`QueryRecord`
per answered query, so the CLI can draw a progress bar and the app can stream
status from the same code; :meth:`Learner.run` drains it.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from dempref.core.acquisition import Acquisition
from dempref.core.belief import (
    BETA_DEMO_MAX,
    DEMO_LIKELIHOODS,
    Belief,
    BeliefSamples,
    SamplerSettings,
)
from dempref.core.choice import ChoiceModel
from dempref.core.objective import Selection
from dempref.core.stopping import CostFunction, should_stop
from dempref.core.strategies import Maximize, Strategy
from dempref.errors import InputError, InputTypeError
from dempref.learner_spec import LearnerParts, LearnerSpec, describe_learner
from dempref.queries.sets import QuerySource
from dempref.rewards import as_reward
from dempref.rewards.base import (
    DEFAULT_NORMALIZER_SIZE,
    FIT_SIZE,
    NORMALIZER_SEED,
    BoundReward,
    make_belief,
    reward_alignment,
    with_normalizer,
)
from dempref.rewards.linear import LinearReward
from dempref.util._checks import check_index, check_positive_int
from dempref.util.seeding import RngLike, as_generator

if TYPE_CHECKING:
    from dempref.rewards.base import Reward

Answerer = Callable[[np.ndarray], int]
"""Anything that answers a query ``(K, d)`` with an integer answer."""

__all__ = [  # the normalizer's and the fit's sizes and seed live with the rewards
    "DEFAULT_NORMALIZER_SIZE",
    "FIT_SIZE",
    "NORMALIZER_SEED",
    "History",
    "Learner",
    "QueryRecord",
    "make_learner",
]


@dataclass(frozen=True)
class QueryRecord:
    """One asked query.

    Attributes:
        number: 1 for the first query asked.
        index: index of the query in the set.
        options: trajectory indices of its options.
        answer: the answer.
        value: acquisition value (bits for information gain).
        cost: its cost.
        objective: ``value - cost``.
        alignment: alignment after the update, when true weights are known.
        seconds_select: time spent selecting the query.
        seconds_sample: time spent updating the belief.
        used: whether the answer entered the belief.
    """

    number: int
    index: int
    options: tuple[int, ...]
    answer: int
    value: float
    cost: float
    objective: float
    alignment: float | None
    seconds_select: float
    seconds_sample: float
    used: bool = True


@dataclass
class History:
    """Everything a learning run did."""

    records: list[QueryRecord] = field(default_factory=list)
    initial_alignment: float | None = None
    stopped_early: bool = False
    final_selection: Selection | None = None

    @property
    def alignments(self) -> list[float]:
        """Alignment before any query, then after each query (when known)."""
        values = [self.initial_alignment] + [r.alignment for r in self.records]
        return [float(v) for v in values if v is not None]


def _check_source(source: Any) -> None:
    """Refuse, with what to pass instead, a query source of the wrong kind (it would fail
    deep inside with an AttributeError)."""
    needed = ("n_options", "d", "query", "options", "reference_trajectories")
    if not all(hasattr(source, name) for name in needed):
        raise InputTypeError(
            "`query_set` must be a QuerySet or another QuerySource; got "
            f"{type(source).__name__}. Build one from trajectory features with "
            "dempref.queries.sets.QuerySet.from_features(features)."
        )


def _user_answer(user: Answerer, query: np.ndarray) -> int:
    """The user's answer to ``query``, checked to be an integer (an integral float is
    taken; ``None``, a string, a bool or 1.5 are refused, never truncated)."""
    answer = user(query)
    if isinstance(answer, float | np.floating) and float(answer).is_integer():
        return int(answer)
    if isinstance(answer, bool | np.bool_) or not isinstance(answer, int | np.integer):
        raise InputTypeError(
            "the `user` callable must return the answer as an integer (the chosen option's "
            f"index, or the choice model's code for About Equal); it returned "
            f"{type(answer).__name__} {answer!r}."
        )
    return int(answer)


class Learner:
    """DemPref: a belief, a query set and an acquisition function.

    Build one with :meth:`from_spec` from a :class:`~dempref.learner_spec.LearnerSpec`
    (``make_learner`` is the same constructor)::

        learner = Learner.from_spec(LearnerSpec(choice="weak", beta=1.0), query_set, rng=0)

    The spec resolves itself once into its :class:`~dempref.learner_spec.LearnerParts`,
    and the learner binds the reward to its query source and builds the belief from them.

    ``Learner(query_set, choice, acquisition=..., cost=..., ...)``, the keyword form of
    earlier releases, still works for one release and warns (a
    :class:`DeprecationWarning`): its arguments are described by a spec where a spec can
    describe them (a registered choice model by its name, ``beta`` and ``delta``, ...);
    an object it cannot describe (an unregistered choice model, a custom
    :class:`Acquisition`) replaces the spec's part. Its arguments are the spec's fields
    of the same names and the keywords of :meth:`from_spec`, with these:

    Args:
        query_set: candidate queries (the ``source`` of :meth:`from_spec`).
        choice: the human choice model assumed for the answers.
        acquisition: ``"information"`` (default), ``"volume"``, ``"random"``
            or an :class:`Acquisition`.
        cost: cost of a query; with information gain the learner stops when
            the best ``value - cost`` is negative (Theorem 3). ``None``: no cost.
        delta_max, beta_max: ``None``: the bound the choice model declares in its
            ``learnable`` (5 and 10 for the built-in models).
        sampler: sampler settings; default the reward's.
        reward: a reward model (:mod:`dempref.rewards`) or its registered name;
            ``None`` is a deprecated spelling of the linear reward.

    Attributes:
        spec: the :class:`~dempref.learner_spec.LearnerSpec` it was built from (of the
            keyword form: the spec of what a spec could describe).
        parts: the :class:`~dempref.learner_spec.LearnerParts` it was assembled from.
    """

    def __init__(
        self,
        query_set: QuerySource,
        choice: ChoiceModel,
        *,
        acquisition: str | Acquisition = "information",
        cost: CostFunction | None = None,
        demonstrations: Any = None,
        beta_demo: float | None = None,
        demo_likelihood: str = DEMO_LIKELIHOODS[0],
        demo_normalizer: Any = None,
        demo_normalizer_size: int = DEFAULT_NORMALIZER_SIZE,
        learn: tuple[str, ...] = (),
        delta_max: float | None = None,
        beta_max: float | None = None,
        beta_demo_max: float = BETA_DEMO_MAX,
        sampler: SamplerSettings | None = None,
        reward: Reward | str | None = LinearReward(),  # noqa: B008 - frozen, no settings
        exclude_asked: bool = True,
        batch_size: int = 1,
        batch_method: str = "greedy",
        n_threads: int | None = None,
        rng: RngLike = None,
    ) -> None:
        warnings.warn(
            "Learner(query_set, choice, ...) with keywords is deprecated and will be removed "
            "in the next release; build the learner from a specification with "
            "Learner.from_spec(LearnerSpec(...), query_set, rng) (or make_learner).",
            DeprecationWarning,
            stacklevel=2,
        )
        spec, overrides = describe_learner(
            choice=choice,
            acquisition=acquisition,
            cost=cost,
            reward=as_reward(reward),
            sampler=sampler,
            beta_demo=beta_demo,
            demo_likelihood=demo_likelihood,
            demo_normalizer_size=demo_normalizer_size,
            learn=learn,
            delta_max=delta_max,
            beta_max=beta_max,
            beta_demo_max=beta_demo_max,
            exclude_asked=exclude_asked,
            batch_size=batch_size,
            batch_method=batch_method,
        )
        self._assemble(
            spec,
            query_set,
            rng,
            overrides=overrides,
            demonstrations=demonstrations,
            demo_normalizer=demo_normalizer,
            n_threads=n_threads,
        )

    @classmethod
    def from_spec(
        cls,
        spec: LearnerSpec,
        source: QuerySource,
        rng: RngLike = None,
        *,
        demonstrations: Any = None,
        demo_normalizer: Any = None,
        cost: CostFunction | None = None,
        n_threads: int | None = None,
    ) -> Learner:
        """The learner ``spec`` describes, on the queries of ``source``.

        Args:
            spec: the learner's settings.
            source: candidate queries: a :class:`~dempref.queries.sets.QuerySet`, or any
                :class:`~dempref.queries.sets.QuerySource` (e.g. continuous optimization).
            rng: the learner's Generator or seed (its sampler and random choices).
            demonstrations: ``(L, d)`` features of demonstrations the belief starts from.
            demo_normalizer: ``(N, d)`` trajectories a demonstration is compared with;
                default ``spec.demo_normalizer_size`` trajectories of ``source``
                (:meth:`~dempref.queries.sets.QuerySource.reference_trajectories`, a fixed
                draw of seed ``NORMALIZER_SEED``, independent of the learner's randomness).
            cost: a cost function that replaces the spec's (e.g. one whose scale was
                measured on the query set).
            n_threads: threads one selection may use (scanning a discrete set; a property
                of the machine, not of the learner); default the number of CPUs, at most 4.

        Raises:
            InputTypeError: ``spec`` is not a :class:`~dempref.learner_spec.LearnerSpec`
                (a dict is read with :meth:`~dempref.learner_spec.LearnerSpec.from_json`),
                or ``source`` is not a query source.
        """
        if not isinstance(spec, LearnerSpec):
            raise InputTypeError(
                f"`spec` must be a LearnerSpec; got {type(spec).__name__}"
                + (
                    ". Read a dict of settings with LearnerSpec.from_json(settings)."
                    if isinstance(spec, Mapping)
                    else f" {spec!r}."
                )
            )
        learner = cls.__new__(cls)
        learner._assemble(
            spec,
            source,
            rng,
            overrides={} if cost is None else {"cost": cost},
            demonstrations=demonstrations,
            demo_normalizer=demo_normalizer,
            n_threads=n_threads,
        )
        return learner

    def _assemble(
        self,
        spec: LearnerSpec,
        source: QuerySource,
        rng: RngLike,
        *,
        overrides: Mapping[str, Any],
        demonstrations: Any,
        demo_normalizer: Any,
        n_threads: int | None,
    ) -> None:
        """The one place a learner is put together: ``spec`` resolves into its parts (the
        ``overrides`` replacing some), which meet the query source; the reward is bound to
        it, and the belief is built and sampled."""
        _check_source(source)
        parts: LearnerParts = replace(spec.parts(), **overrides)
        parts.choice.check_options(source.n_options)
        self.spec = spec
        self.parts = parts
        self.query_set = source
        self.choice = parts.choice
        self.strategy: Strategy = parts.strategy
        self.acquisition: Acquisition | None = getattr(self.strategy, "acquisition", None)
        self.cost = parts.cost
        # The reward model's one seam: the search and the belief see its inputs.
        self.reward: BoundReward = parts.reward.bind(source)
        self._search: QuerySource = self.reward.source
        self.sampler = parts.sampler or self.reward.sampler
        self.exclude_asked = parts.exclude_asked
        self.batch_size = parts.batch_size
        self.batch_method = parts.batch_method
        self.n_threads = None if n_threads is None else check_positive_int("n_threads", n_threads)
        self.rng = as_generator(rng)
        self.excluded: list[int] = []
        self.demo_normalizer_size = parts.belief.demo_normalizer_size
        self.belief: Belief = make_belief(
            self.reward,
            self.choice,
            demonstrations=demonstrations,
            demo_normalizer=demo_normalizer,
            **parts.belief.keywords(),
        )
        self.samples: BeliefSamples = self.belief.sample(self.sampler, rng=self.rng)
        self.n_asked = 0

    def _reward_features(self, features: Any) -> np.ndarray:
        """Trajectory features ``(..., d)`` as the belief sees them (``z`` for a GP reward)."""
        return self.reward.map(features)

    def reward_samples(self, features: Any) -> np.ndarray:
        """Rewards ``(M, N)`` of trajectories ``(N, d)`` under each belief sample; their
        mean over samples is the posterior-mean reward (the reward is linear in the weights)."""
        return self.samples.weights @ np.atleast_2d(self._reward_features(features)).T

    def mean_reward(self, features: Any, *, chunk: int = 20_000) -> np.ndarray:
        """The posterior-mean reward ``(N,)`` of trajectories ``(N, d)``: the reward under
        the mean of the samples, as the reward is linear in the weights (chunks of
        ``chunk`` trajectories, so a large set's ``z`` is never held at once)."""
        phi = np.atleast_2d(np.asarray(features, dtype=np.float64))
        mean = self.samples.weights.mean(axis=0)
        if not len(phi):
            return np.zeros(0)
        return np.concatenate(
            [self._reward_features(phi[i : i + chunk]) @ mean for i in range(0, len(phi), chunk)]
        )

    def answer_probabilities(self, index: int) -> np.ndarray:
        """Each answer's probability to query ``index`` ``(n_answers,)``: its mean over the
        belief samples (the posterior predictive), with the reward's features."""
        query = self._reward_features(self.query_set.query(index))
        log_probs = self.choice.log_probs(self.samples.weights, query[None])  # (M, 1, A)
        return np.exp(log_probs).mean(axis=0)[0]

    def linear_weights(self) -> np.ndarray:
        """Weights ``(M, d)`` in the trajectory features, one per belief sample: the samples
        themselves for a reward linear in the features; otherwise each sample's
        least-squares linear fit over :data:`FIT_SIZE` trajectories of the source
        (:meth:`dempref.rewards.base.BoundReward.linear_weights`)."""
        return np.asarray(self.reward.linear_weights(self.samples.weights))

    def estimate(self) -> np.ndarray:
        """The point estimate ``(d,)``: the unit-norm mean of :meth:`linear_weights`."""
        mean = self.linear_weights().mean(axis=0)
        norm = np.linalg.norm(mean)
        return mean / norm if norm > 0 else mean

    def alignment(self, true_weights: Any) -> float:
        """Alignment of the belief with ``true_weights`` ``(d,)``
        (:func:`dempref.core.metrics.alignment`) through :meth:`linear_weights` (for a GP
        reward what :func:`dempref.core.metrics.fitted_alignment` measures)."""
        return reward_alignment(self.reward, true_weights, self.samples)

    # ----- one step at a time (the app uses these) -----------------------------------------
    def select(self) -> Selection:
        """The next query by the learner's strategy: the best under the current belief, or
        a uniform pick for ``"random"``."""
        return self.strategy.select(
            self._search,
            self.samples,
            self.choice,
            cost=self.cost,
            exclude=self.excluded,
            rng=self.rng,
            n_threads=self.n_threads,
        )

    def select_batch(
        self,
        batch_size: int,
        method: str = "greedy",
        *,
        reduced_size: int | None = None,
        gamma: float = 1.0,
    ) -> list[Selection]:
        """``batch_size`` distinct queries to ask before the next update.

        See :func:`dempref.queries.batch.select_batch` for the methods. Needs a
        discrete :class:`~dempref.queries.sets.QuerySet` as the query source.
        """
        from dempref.queries.batch import DEFAULT_REDUCED_SIZE, select_batch, select_random_batch
        from dempref.queries.sets import QuerySet

        if not isinstance(self.query_set, QuerySet):
            raise InputError(
                "batch selection needs a discrete query set (a QuerySet); this learner's "
                f"queries come from {type(self.query_set).__name__}."
            )
        if method in self.reward.spec.refused_batch_methods:
            # E.g. a convex hull of feature differences is intractable in a GP reward's D
            # dimensions (qhull crashed the process at D = 40).
            why = self.reward.spec.refusals.get(
                "refused_batch_methods", f"{self.reward.spec.title} refuses {method}"
            )
            raise InputError(f"{why}; use greedy, medoids, dpp or successive-elimination.")
        source: Any = self._search  # a GP reward's set in z-space reads as a QuerySet does
        settings = {
            "batch_size": batch_size,
            "method": method,
            "reduced_size": max(reduced_size or DEFAULT_REDUCED_SIZE, batch_size),
            "gamma": gamma,
            "exclude": self.excluded,
        }
        if not isinstance(self.strategy, Maximize):
            return select_random_batch(source, cost=self.cost, rng=self.rng, **settings)
        objective = self.strategy.objective(self.samples, self.choice, self.cost, self.rng)
        return select_batch(source, objective, **settings)

    def should_stop(self, selection: Selection) -> bool:
        """Theorem 3: stop when the best objective is negative (information gain with a cost)."""
        return (
            self.cost is not None
            and self.strategy.supports_stopping
            and should_stop(selection.objective)
        )

    def update(self, index: int, answer: int, *, use: bool = True) -> None:
        """Condition on ``answer`` to query ``index`` and resample the belief.

        With ``use=False`` the answer is dropped and the query is removed
        from the candidates (the "drop About Equal" variant).

        Raises:
            InputTypeError: ``index`` is not an integer (1.5, ``True``, NaN, ``"3"``).
            InputError: ``index`` is out of the query set, or ``answer`` is not one of the
                choice model's answers.
        """
        index = self._check_index(index)
        self.n_asked += 1
        if self.exclude_asked or not use:
            self.excluded.append(int(index))
        if not use:
            return
        self.belief = self.belief.with_answer(
            self._reward_features(self.query_set.query(index)), answer
        )
        self.samples = self.belief.sample(self.sampler, rng=self.rng, init=self.samples)

    def update_batch(
        self, indices: Sequence[int], answers: Sequence[int], *, use: Sequence[bool] | None = None
    ) -> None:
        """Condition on the answers to a batch of queries, then resample the belief once."""
        if len(indices) != len(answers) or (use is not None and len(use) != len(indices)):
            raise InputError(
                f"`indices` ({len(indices)}), `answers` ({len(answers)}) and `use` must have "
                "one entry per query of the batch."
            )
        flags = list(use) if use is not None else [True] * len(indices)
        indices = [self._check_index(index, "indices") for index in indices]
        belief = self.belief
        for index, answer, keep in zip(indices, answers, flags, strict=True):
            self.n_asked += 1
            if self.exclude_asked or not keep:
                self.excluded.append(int(index))
            if keep:
                belief = belief.with_answer(
                    self._reward_features(self.query_set.query(int(index))), int(answer)
                )
        if any(flags):
            self.belief = belief
            self.samples = self.belief.sample(self.sampler, rng=self.rng, init=self.samples)

    def _check_index(self, index: Any, name: str = "index") -> int:
        """``index`` checked to be an integer naming a query of the source."""
        return check_index(name, index, getattr(self.query_set, "n_queries", None))

    def add_demonstrations(self, features: Any) -> None:
        """Condition on more demonstrations and resample."""
        self.belief = self._with_normalizer().with_demonstrations(self._reward_features(features))
        self.samples = self.belief.sample(self.sampler, rng=self.rng, init=self.samples)

    def _with_normalizer(self) -> Belief:
        """The belief, with the trajectories a demonstration is compared with (drawn from the
        query source the first time a demonstration comes, for the normalized likelihood)."""
        return with_normalizer(self.belief, self.reward, self.demo_normalizer_size)

    # ----- the loop ---------------------------------------------------------------------
    def iterate(
        self,
        user: Answerer,
        *,
        max_queries: int,
        true_weights: Any = None,
        use_answer: Callable[[int], bool] | None = None,
        history: History | None = None,
        batch_size: int | None = None,
        batch_method: str | None = None,
        stopping: bool = True,
    ) -> Iterator[QueryRecord]:
        """Ask up to ``max_queries`` queries, yielding a record after each.

        Args:
            user: answers a query's features ``(K, d)`` with an integer.
            max_queries: the budget.
            true_weights: for the alignment metric (simulations; :meth:`alignment`).
            use_answer: decides from an answer whether it enters the belief
                (default: always).
            history: filled in as the loop runs (initial alignment, records,
                whether the stopping rule ended it).
            batch_size: queries asked per belief update (``b``); with ``b > 1``
                the learner selects ``b`` queries by ``batch_method``
                (:mod:`dempref.queries.batch`), asks them all, then updates once.
                The records of a batch share its alignment, and its
                selection and sampling times are split evenly among them.
                Default: the learner's.
            batch_method: a method of :data:`dempref.queries.batch.BATCH_METHODS`;
                default the learner's.
            stopping: end the loop by the optimal-stopping rule (with a cost); with
                ``False`` the records still carry each query's objective, so that
                stopping can be evaluated afterwards on the whole run.
        """
        check_positive_int("max_queries", max_queries, minimum=0)
        batch_size = check_positive_int(
            "batch_size", self.batch_size if batch_size is None else batch_size
        )
        batch_method = self.batch_method if batch_method is None else batch_method
        history = history if history is not None else History()
        if true_weights is not None and history.initial_alignment is None:
            history.initial_alignment = self.alignment(true_weights)
        if batch_size > 1:
            yield from self._iterate_batches(
                user,
                max_queries,
                true_weights,
                use_answer,
                history,
                batch_size,
                batch_method,
                stopping,
            )
            return
        for number in range(1, max_queries + 1):
            start = time.perf_counter()
            selection = self.select()
            seconds_select = time.perf_counter() - start
            history.final_selection = selection
            if stopping and self.should_stop(selection):
                history.stopped_early = True
                return
            answer = _user_answer(user, self.query_set.query(selection.index))
            use = use_answer(answer) if use_answer is not None else True
            start = time.perf_counter()
            self.update(selection.index, answer, use=use)
            seconds_sample = time.perf_counter() - start
            value = None if true_weights is None else self.alignment(true_weights)
            record = self._record(
                number, selection, answer, use, value, seconds_select, seconds_sample
            )
            history.records.append(record)
            yield record

    def _record(
        self,
        number: int,
        selection: Selection,
        answer: int,
        used: bool,
        value: float | None,
        seconds_select: float,
        seconds_sample: float,
    ) -> QueryRecord:
        return QueryRecord(
            number=number,
            index=selection.index,
            options=self.query_set.options(selection.index),
            answer=answer,
            value=selection.value,
            cost=selection.cost,
            objective=selection.objective,
            alignment=value,
            seconds_select=seconds_select,
            seconds_sample=seconds_sample,
            used=used,
        )

    def _iterate_batches(
        self,
        user: Answerer,
        max_queries: int,
        true_weights: Any,
        use_answer: Callable[[int], bool] | None,
        history: History,
        batch_size: int,
        batch_method: str,
        stopping: bool,
    ) -> Iterator[QueryRecord]:
        number = 0
        while number < max_queries:
            start = time.perf_counter()
            selections = self.select_batch(min(batch_size, max_queries - number), batch_method)
            seconds_select = (time.perf_counter() - start) / len(selections)
            history.final_selection = selections[0]
            if stopping and self.should_stop(selections[0]):
                history.stopped_early = True
                return
            answers = [_user_answer(user, self.query_set.query(s.index)) for s in selections]
            uses = [use_answer(a) if use_answer is not None else True for a in answers]
            start = time.perf_counter()
            self.update_batch([s.index for s in selections], answers, use=uses)
            seconds_sample = (time.perf_counter() - start) / len(selections)
            value = None if true_weights is None else self.alignment(true_weights)
            for selection, answer, use in zip(selections, answers, uses, strict=True):
                number += 1
                record = self._record(
                    number, selection, answer, use, value, seconds_select, seconds_sample
                )
                history.records.append(record)
                yield record

    def run(
        self,
        user: Answerer,
        *,
        max_queries: int,
        true_weights: Any = None,
        use_answer: Callable[[int], bool] | None = None,
        batch_size: int | None = None,
        batch_method: str | None = None,
        stopping: bool = True,
    ) -> History:
        """Run :meth:`iterate` to the end and return the :class:`History`."""
        history = History()
        for _ in self.iterate(
            user,
            max_queries=max_queries,
            true_weights=true_weights,
            use_answer=use_answer,
            history=history,
            batch_size=batch_size,
            batch_method=batch_method,
            stopping=stopping,
        ):
            pass
        return history


def make_learner(
    spec: LearnerSpec,
    source: QuerySource,
    rng: RngLike = None,
    *,
    demonstrations: Any = None,
    demo_normalizer: Any = None,
    cost: CostFunction | None = None,
    n_threads: int | None = None,
) -> Learner:
    """:meth:`Learner.from_spec` by its other name (the same constructor, the same
    arguments): the learner ``spec`` describes, on the queries of ``source``."""
    return Learner.from_spec(
        spec,
        source,
        rng,
        demonstrations=demonstrations,
        demo_normalizer=demo_normalizer,
        cost=cost,
        n_threads=n_threads,
    )
