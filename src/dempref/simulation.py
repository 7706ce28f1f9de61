"""One simulated learning run: a simulated user teaches a learner.

This composes the library for ``dempref simulate``: a :class:`~dempref.learner_spec.LearnerSpec`,
a simulated user and its demonstrations, and the run driver
(:class:`~dempref.runs.SimulatedRun`, which the experiments share); the
:class:`SimulationResult` is a view of the run. The user's weights, demonstrations and
answers, and the learner's randomness come from independent child seeds of one seed, so
the same seed always gives the same run.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dempref import runs
from dempref.datasets import Dataset
from dempref.errors import InputError
from dempref.learner import QueryRecord
from dempref.learner_spec import LearnerSpec
from dempref.queries.sets import QuerySet
from dempref.runs import SeedTree, SimulatedRun, simulated_user
from dempref.users import check_user_beta
from dempref.util._checks import check_positive_int

MAX_QUERIES = 10_000
"""Most queries of one simulated run (a run of more would take hours)."""


@dataclass(frozen=True)
class SimulationConfig:
    """Settings of one simulated run (the options of ``dempref simulate``).

    Attributes:
        learner: the learner; its choice model and ``delta`` are also the simulated
            user's, and its ``beta`` too unless ``user_beta`` is given.
        n_queries: the budget of queries.
        n_demos: demonstrations the user gives before any query.
        true_weights: the user's weights; default uniform on the unit sphere.
        user_beta: the simulated user's rationality (``math.inf``: always the better
            option); ``None``: the learner's ``beta``.
    """

    learner: LearnerSpec = field(default_factory=LearnerSpec)
    n_queries: int = 20
    n_demos: int = 0
    true_weights: tuple[float, ...] | None = None
    user_beta: float | None = None

    def __post_init__(self) -> None:
        check_user_beta(self.user_beta)
        check_positive_int("queries", self.n_queries, minimum=0)
        if self.n_queries > MAX_QUERIES:
            raise InputError(
                f"`queries` must be at most {MAX_QUERIES:,} (each is a query selection and a "
                f"belief update); got {self.n_queries:,}."
            )
        check_positive_int("demos", self.n_demos, minimum=0)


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

        Only results of :func:`simulate` / :func:`simulate_iter` of a linear reward know
        their belief (a GP reward's belief holds ``z``-features, not the trajectories').
        """
        belief = getattr(self, "_belief", None)
        if belief is None:
            raise InputError(
                "this result does not hold a belief over trajectory features (a GP reward's "
                "is over z-features); rerun the simulation with the linear reward."
            )
        return Dataset.from_belief(
            belief,
            feature_names=feature_names,
            true_weights=self.true_weights,
            metadata={"source": "dempref simulate"},
        )


def simulate_iter(
    query_set: QuerySet,
    config: SimulationConfig,
    *,
    seed: int = 0,
    domain: str | None = None,
    demo_source: str = "optimize",
    cache_dir: Path | None = None,
) -> Iterator[QueryRecord | SimulationResult]:
    """Run a simulation, yielding each :class:`QueryRecord`, then the :class:`SimulationResult`.

    Args:
        query_set: candidate queries.
        config: settings.
        seed: seed of the run (:meth:`~dempref.runs.SeedTree.of_run`).
        domain: the domain of the query set, for optimized demonstrations.
        demo_source: ``"optimize"`` (trajectory optimization in ``domain`` under the
            true weights; cached in ``cache_dir``) or ``"best-in-set"`` (the user's
            best trajectories of the set; always without a domain).
        cache_dir: where optimized demonstrations are cached (default dempref's cache).
    """
    seeds = SeedTree.of_run(seed)
    spec = config.learner
    user = simulated_user(
        spec, query_set.d, seeds, weights=config.true_weights, beta=config.user_beta
    )
    demos = runs.demonstrations(
        user,
        config.n_demos,
        source=demo_source,
        query_set=query_set,
        seed=seeds.demonstrations,
        domain=domain,
        cache_dir=cache_dir,
    )
    run = SimulatedRun(spec, query_set, user, seeds=seeds, demonstrations=demos)
    for record in run.iterate(max_queries=config.n_queries):
        if record.query is not None:
            yield record.query
    yield _result(run)


def simulate(query_set: QuerySet, config: SimulationConfig, *, seed: int = 0) -> SimulationResult:
    """Run a simulation to the end; see :func:`simulate_iter`."""
    *_, result = simulate_iter(query_set, config, seed=seed)
    return result


def _result(run: SimulatedRun) -> SimulationResult:
    """The result: a view of the run's learner, history and user."""
    user, learner, history = run.user, run.learner, run.history
    records = history.records
    result = SimulationResult(
        true_weights=(user.weights / np.linalg.norm(user.weights)).tolist(),
        estimate=learner.estimate().tolist(),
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
    if learner.reward.spec.linear_in_features:  # a belief over Phi's weights, to export
        result._belief = learner.belief  # not a field: kept out of the JSON
    return result
