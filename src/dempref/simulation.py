"""One simulated learning run: a simulated user teaches a learner.

This composes the library for the ``dempref simulate`` command and the
experiments: the user's weights, demonstrations and answers, and the
learner's own randomness come from independent child seeds of one seed, so
the same seed always gives the same run.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from dempref._checks import as_float_array, check_choice, check_nonnegative, check_positive_int
from dempref.batch import BATCH_METHODS
from dempref.belief import DEMO_LIKELIHOODS, SamplerSettings
from dempref.choice import make_choice_model
from dempref.datasets import Dataset
from dempref.errors import InputError
from dempref.learner import History, Learner, QueryRecord
from dempref.queries import QuerySet
from dempref.seeding import unit_sphere
from dempref.stopping import make_cost
from dempref.users import CALIBRATED_BETA, SimulatedUser

MAX_QUERIES = 10_000
"""Most queries of one simulated run (a run of more would take hours)."""


@dataclass(frozen=True)
class SimulationConfig:
    """Settings of one simulated run (the options of ``dempref simulate``)."""

    acquisition: str = "information"
    query: str = "weak"
    n_queries: int = 20
    n_demos: int = 0
    n_samples: int = 100
    beta: float = CALIBRATED_BETA
    delta: float = 1.0
    beta_demo: float | None = None
    demo_likelihood: str = "normalized"
    cost: float | None = None
    cost_kind: str = "constant"
    true_weights: tuple[float, ...] | None = None
    learn: tuple[str, ...] = ()
    sampler: SamplerSettings = field(default_factory=SamplerSettings)
    batch_size: int = 1
    batch_method: str = "greedy"

    def __post_init__(self) -> None:
        check_positive_int("queries", self.n_queries, minimum=0)
        if self.n_queries > MAX_QUERIES:
            raise InputError(
                f"`queries` must be at most {MAX_QUERIES:,} (each is a query selection and a "
                f"belief update); got {self.n_queries:,}."
            )
        check_positive_int("demos", self.n_demos, minimum=0)
        check_positive_int("samples", self.n_samples)
        check_nonnegative("beta", self.beta)
        check_nonnegative("delta", self.delta)
        if self.beta_demo is not None:
            check_nonnegative("beta_demo", self.beta_demo)
        check_choice("demo_likelihood", self.demo_likelihood, DEMO_LIKELIHOODS)
        if self.cost is not None:
            check_nonnegative("cost", self.cost)
        check_positive_int("batch_size", self.batch_size)
        check_choice("batch_method", self.batch_method, BATCH_METHODS)


@dataclass
class SimulationResult:
    """What a run produced (the JSON of ``dempref simulate --json``)."""

    true_weights: list[float]
    estimate: list[float]
    alignment: list[float]
    answers: list[int]
    objective: list[float]
    wrong_answers: int
    about_equal: int
    queries_asked: int
    stopped_early: bool
    seconds_per_query: list[float]
    acceptance_rate: float
    ess: float
    records: list[dict[str, Any]]

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return asdict(self)

    def to_dataset(self, *, feature_names: Any = None) -> Dataset:
        """The run's demonstrations, queries and answers as a :class:`~dempref.datasets.Dataset`.

        Only results of :func:`simulate` / :func:`simulate_iter` know their belief.
        """
        belief = getattr(self, "_belief", None)
        if belief is None:
            raise InputError("this result does not hold its belief; rerun the simulation.")
        return Dataset.from_belief(
            belief,
            feature_names=feature_names,
            true_weights=self.true_weights,
            metadata={"source": "dempref simulate"},
        )


def _sampler_for(config: SimulationConfig) -> SamplerSettings:
    settings = config.sampler
    if settings.n_samples == config.n_samples:
        return settings
    chains = max(
        k
        for k in range(1, min(config.n_samples, settings.n_chains) + 1)
        if config.n_samples % k == 0
    )
    return SamplerSettings(
        config.n_samples,
        settings.burn_in,
        settings.thin,
        chains,
        settings.proposal_scale,
        settings.adapt,
    )


def simulate_iter(
    query_set: QuerySet,
    config: SimulationConfig,
    *,
    seed: int = 0,
    demonstrations: Callable[[SimulatedUser, int], np.ndarray] | None = None,
) -> Iterator[QueryRecord | SimulationResult]:
    """Run a simulation, yielding each :class:`QueryRecord`, then the :class:`SimulationResult`.

    Args:
        query_set: candidate queries.
        config: settings.
        seed: seed of the run.
        demonstrations: ``(user, L) -> (L, d)`` demonstration features; default
            the user's ``L`` best trajectories of the set.
    """
    user_seed, learner_seed, answer_seed = np.random.SeedSequence(seed).spawn(3)
    choice = make_choice_model(config.query, beta=config.beta, delta=config.delta)
    if config.true_weights is not None:
        weights = as_float_array("true_weights", config.true_weights, ndim=1, shape_hint="(d,)")
        if len(weights) != query_set.d:
            raise InputError(
                f"`true_weights` has {len(weights)} values but the query set has "
                f"d = {query_set.d} features."
            )
        user = SimulatedUser(weights, choice, np.random.default_rng(answer_seed))
    else:
        weights = unit_sphere(1, query_set.d, rng=np.random.default_rng(user_seed))[0]
        user = SimulatedUser(weights, choice, np.random.default_rng(answer_seed))
    demos = None
    if config.n_demos:
        if demonstrations is not None:
            demos = demonstrations(user, config.n_demos)
        else:
            trajectories = query_set.trajectory_features
            demos = trajectories[user.best_trajectories(trajectories, config.n_demos)]
    cost = None if config.cost is None else make_cost(config.cost_kind, config.cost)
    learner = Learner(
        query_set,
        choice,
        acquisition=config.acquisition,
        cost=cost,
        demonstrations=demos,
        beta_demo=config.beta_demo,
        demo_likelihood=config.demo_likelihood,
        learn=config.learn,
        sampler=_sampler_for(config),
        rng=np.random.default_rng(learner_seed),
    )
    history = History()
    yield from learner.iterate(
        user,
        max_queries=config.n_queries,
        true_weights=user.weights,
        history=history,
        batch_size=config.batch_size,
        batch_method=config.batch_method,
    )
    yield _result(user, learner, history)


def simulate(query_set: QuerySet, config: SimulationConfig, *, seed: int = 0) -> SimulationResult:
    """Run a simulation to the end; see :func:`simulate_iter`."""
    *_, result = simulate_iter(query_set, config, seed=seed)
    return result


def _result(user: SimulatedUser, learner: Learner, history: History) -> SimulationResult:
    records = history.records
    result = SimulationResult(
        true_weights=(user.weights / np.linalg.norm(user.weights)).tolist(),
        estimate=learner.samples.mean_direction().tolist(),
        alignment=history.alignments,
        answers=[r.answer for r in records],
        objective=[r.objective for r in records],
        wrong_answers=user.n_wrong,
        about_equal=user.n_about_equal,
        queries_asked=len(records),
        stopped_early=history.stopped_early,
        seconds_per_query=[r.seconds_select + r.seconds_sample for r in records],
        acceptance_rate=learner.samples.acceptance_rate,
        ess=learner.samples.ess,
        records=[asdict(r) for r in records],
    )
    result._belief = learner.belief  # not a field: kept out of the JSON
    return result
