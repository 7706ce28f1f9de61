"""Simulated users, their demonstrations, and the one driver of a simulated run.

``dempref simulate``, the experiments and the benchmarks draw a simulated user
the same way: its true weights (and, when it is random, its delta) from one
seed, its answers from another, its demonstrations from a third; the learner
gets a fourth. The roots differ (a run's seed, or a sweep's seed with the
domain and the run number), the tree does not.

:class:`SimulatedRun` then teaches the learner: it yields one :class:`RunRecord`
before any query and one per answer. ``dempref simulate``'s
:class:`~dempref.simulation.SimulationResult` and the experiments' rows
(:func:`dempref.experiments.common.teach`) are views of those records.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dempref.core.belief import BeliefSamples
from dempref.core.stopping import CostFunction
from dempref.errors import InputError, InputTypeError
from dempref.learner import History, Learner, QueryRecord, make_learner
from dempref.learner_spec import LearnerSpec
from dempref.queries.sets import QuerySet, QuerySource
from dempref.users import SimulatedUser
from dempref.util import files
from dempref.util._checks import as_float_array, check_choice, check_positive_int
from dempref.util.seeding import unit_sphere

DEMO_SOURCES = ("optimize", "best-in-set", "authors")
"""Where a simulated user's demonstrations come from: trajectory optimization under its
true weights, its best trajectories of the query set, or the authors' procedures
(a domain with ``features="paper"``; :func:`dempref.domains.trajopt.authors_demonstrations`)."""


@dataclass(frozen=True)
class SeedTree:
    """The independent seeds of one simulated run.

    Attributes:
        user: the true weights (then a random delta).
        answers: the user's answers.
        learner: the learner's sampler and choices.
        demonstrations: demonstration ``i`` is optimized from its child ``i``, so a
            user who gives 1 or 3 demonstrations gives the same first one.
    """

    user: np.random.SeedSequence
    answers: np.random.SeedSequence
    learner: np.random.SeedSequence
    demonstrations: np.random.SeedSequence

    @classmethod
    def of_run(cls, seed: int) -> SeedTree:
        """The seeds of a ``dempref simulate`` run of seed ``seed``."""
        user, learner, answers = np.random.SeedSequence(seed).spawn(3)
        return cls(user, answers, learner, np.random.SeedSequence([seed, 1]))


def simulated_user(
    spec: LearnerSpec,
    d: int,
    seeds: SeedTree,
    *,
    weights: Any = None,
    random_delta: tuple[float, float] | None = None,
    beta: float | None = None,
) -> SimulatedUser:
    """A simulated user who answers by ``spec``'s choice model, beta and delta.

    Args:
        spec: the choice model, its ``beta`` and ``delta``.
        d: feature dimension.
        seeds: the run's seeds.
        weights: true weights ``(d,)``; default uniform on the unit sphere.
        random_delta: the user's delta is uniform on this range instead.
        beta: the user's own rationality (``math.inf``: noiseless) instead of ``spec``'s.
    """
    rng = np.random.default_rng(seeds.user)
    if weights is None:
        weights = unit_sphere(1, d, rng=rng)[0]
    else:
        weights = as_float_array("true_weights", weights, ndim=1, shape_hint="(d,)")
    if len(weights) != d:
        raise InputError(
            f"`true_weights` has {len(weights)} values but the query set has d = {d} features."
        )
    if random_delta is not None:
        spec = spec.replace(delta=float(rng.uniform(*random_delta)))
    return SimulatedUser(
        weights, spec.choice_model(), np.random.default_rng(seeds.answers), beta=beta
    )


def demonstrations(
    person: SimulatedUser,
    n: int,
    *,
    source: str,
    query_set: QuerySet,
    seed: np.random.SeedSequence,
    domain: str | None = None,
    cache_dir: Path | None = None,
) -> np.ndarray:
    """``n`` demonstrations ``(n, d)`` of ``person``: optimized trajectories of ``domain``,
    the person's best trajectories of the query set, or the authors' demonstrations.

    ``domain`` is a registry key (``"driver"``, or ``"driver@paper"`` for the authors'
    feature map). The authors' demonstrations need a domain with ``features="paper"``;
    they may hold fewer rows than ``n`` (Fetch's single recorded demonstration).
    Optimized and authors' demonstrations are cached on disk (in ``cache_dir``), keyed
    by the domain, the weights and the seed, because runs and experiments share users.
    """
    if source not in DEMO_SOURCES:
        raise InputError(f"`demo_source` must be one of {', '.join(DEMO_SOURCES)}; got {source!r}.")
    if source == "authors":
        return _authors_demos(domain, person.weights, n, seed, cache_dir)
    if not n:
        return np.zeros((0, query_set.d))
    if source == "best-in-set" or domain is None:
        trajectories = query_set.trajectory_features
        return trajectories[person.best_trajectories(trajectories, n)]
    # The children that seed.spawn(n) would give, without changing `seed`.
    children = [
        np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, i)) for i in range(n)
    ]
    return np.stack([_optimized_demo(domain, person.weights, c, cache_dir) for c in children])


def _optimized_demo(
    domain: str, weights: np.ndarray, seed: np.random.SeedSequence, cache_dir: Path | None
) -> np.ndarray:
    from dempref.domains import make
    from dempref.domains.trajopt import budget_for, optimize_trajectory

    identity = [domain, np.round(weights, 12).tolist(), seed.entropy, list(seed.spawn_key)]
    key = hashlib.sha256(json.dumps(identity).encode()).hexdigest()[:24]
    path = (cache_dir or files.cache_dir()) / "demonstrations" / f"{domain}-{key}.npy"
    if path.is_file():
        return np.load(path)
    env = make(domain)
    try:
        rng = np.random.default_rng(seed)
        features = optimize_trajectory(
            env, weights, rng=rng, max_evaluations=budget_for(env)
        ).features
    finally:
        env.close()
    path.parent.mkdir(parents=True, exist_ok=True)
    files.atomic_write(path, lambda tmp: np.save(tmp, features))
    return features


def _authors_demos(
    domain: str | None,
    weights: np.ndarray,
    n: int,
    seed: np.random.SeedSequence,
    cache_dir: Path | None,
) -> np.ndarray:
    from dempref.domains import domain_class, make
    from dempref.domains.trajopt import authors_demonstrations

    if domain is None or domain_class(domain).authors_demos is None:
        raise InputError(
            f"the authors' demonstrations (demo source 'authors') exist for driver, "
            f"lunar_lander and fetch with their feature map (--domain-features paper); "
            f"got domain {domain!r}."
        )
    env = make(domain)
    if not n:
        return np.zeros((0, env.d))
    folder = (cache_dir or files.cache_dir()) / "demonstrations"

    def demonstrate(i: int, _: np.random.Generator) -> Any:
        from dempref.domains import AuthorsDemo

        child = np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, i))
        identity: list[Any] = ["authors", domain, np.round(weights, 12).tolist()]
        if env.authors_demos == "independent":  # the others do not use their seed
            identity += [child.entropy, list(child.spawn_key)]
        key = hashlib.sha256(json.dumps(identity).encode()).hexdigest()[:24]
        path = folder / f"{domain}-authors-{key}.npy"
        if path.is_file():
            return AuthorsDemo(np.load(path))
        demo = env.authors_demonstration(weights, rng=np.random.default_rng(child))
        folder.mkdir(parents=True, exist_ok=True)
        files.atomic_write(path, lambda tmp: np.save(tmp, demo.features))
        return demo

    try:
        return authors_demonstrations(env, weights, n, demonstrate=demonstrate).features
    finally:
        env.close()


ORDERS = ("demonstrations-first", "demonstrations-after")
"""When a run's demonstrations enter the belief whose alignment it measures: before any
query, in the learner's own belief (DemPref); or only in a second belief that gets the
same answers, while the learner chooses its queries without them (Theorem 2's other
order)."""


@dataclass(frozen=True)
class RunRecord:
    """One step of a simulated run.

    Attributes:
        number: 0 before any query; then the number of the query just answered (1 for the
            first).
        alignment: alignment of the measured belief with the user's true weights
            (:func:`~dempref.rewards.base.reward_alignment`): the learner's, or with
            ``order="demonstrations-after"`` the second belief's.
        query: the learner's record of the query; ``None`` at step 0.
        wrong: the answer put first an option of lower true reward.
        about_equal: the answer was About Equal.
        seconds: wall time since the previous record (selection, answer, update and
            alignment; not the time its consumer took).
    """

    number: int
    alignment: float
    query: QueryRecord | None = None
    wrong: bool = False
    about_equal: bool = False
    seconds: float = 0.0


class SimulatedRun:
    """A learner taught by a simulated user: the one run driver of ``dempref simulate``
    (:func:`dempref.simulation.simulate_iter`) and of the experiments
    (:func:`dempref.experiments.common.teach`).

    The learner is :func:`~dempref.learner.make_learner`'s, from ``spec`` on
    ``source`` with the run's demonstrations; :meth:`iterate` yields a :class:`RunRecord`
    before any query, then one per answer.

    The seed plan is ``seeds``, explicit: its ``user``, ``answers`` and ``demonstrations``
    branches drew ``user`` and ``demonstrations`` (:func:`simulated_user`,
    :func:`demonstrations`), and the run draws the learner's randomness from
    ``seeds.learner``. Only the root differs between front ends: ``dempref simulate``
    roots the tree at its seed (:meth:`SeedTree.of_run`), an experiment at the sweep's
    seed, the domain and the run number (:func:`dempref.experiments.common.run_seeds`).
    With ``order="demonstrations-after"`` the measured belief is sampled from
    ``seeds.learner`` and the learner from its child 0, so a run and its
    demonstrations-first twin (same user, same seeds) agree exactly before any query
    (common random numbers).

    Args:
        spec: the learner.
        source: candidate queries (a query set or any query source).
        user: the simulated user: it answers, and its ``weights`` ``(d,)`` are the truth
            the alignment is measured against.
        seeds: the run's seeds.
        demonstrations: ``(L, d)`` features of the user's demonstrations; ``None``: none.
        order: when the demonstrations enter the measured belief (:data:`ORDERS`).
        cost: a query cost that replaces the spec's (e.g. one scaled on the query set).
        n_threads: threads one selection may use.

    Attributes:
        learner: the learner.
        history: what its loop did (initial alignment, records, whether the stopping rule
            ended it).
        user: the simulated user.

    Raises:
        InputTypeError: ``user`` is not a simulated user with true weights, or ``seeds``
            is not a :class:`SeedTree`.
        InputError: ``order`` is not one of :data:`ORDERS` (and whatever
            :func:`~dempref.learner.make_learner` refuses).
    """

    def __init__(
        self,
        spec: LearnerSpec,
        source: QuerySource,
        user: SimulatedUser,
        *,
        seeds: SeedTree,
        demonstrations: Any = None,
        order: str = ORDERS[0],
        cost: CostFunction | None = None,
        n_threads: int | None = None,
    ) -> None:
        if not isinstance(user, SimulatedUser):
            raise InputTypeError(
                "`user` must be a dempref.users.SimulatedUser (true weights that answer by a "
                f"choice model); got {type(user).__name__}. Draw one with "
                "dempref.runs.simulated_user(spec, d, seeds)."
            )
        if not isinstance(seeds, SeedTree):
            raise InputTypeError(
                f"`seeds` must be a dempref.runs.SeedTree; got {type(seeds).__name__}. Use "
                "SeedTree.of_run(seed) for a run of one seed."
            )
        check_choice("order", order, ORDERS)
        self.user = user
        self.history = History()
        self._iterated = False
        measured_rng = np.random.default_rng(seeds.learner)
        after = order == "demonstrations-after"
        if after:
            child = np.random.SeedSequence(
                seeds.learner.entropy, spawn_key=(*seeds.learner.spawn_key, 0)
            )
            learner_rng = np.random.default_rng(child)
        else:
            learner_rng = measured_rng
        self.learner: Learner = make_learner(
            spec,
            source,
            learner_rng,
            demonstrations=None if after else demonstrations,
            cost=cost,
            n_threads=n_threads,
        )
        self._measured = self.learner
        if after and demonstrations is not None and np.size(demonstrations):
            self._measured = make_learner(
                spec, source, measured_rng, demonstrations=demonstrations, cost=cost
            )

    @property
    def samples(self) -> BeliefSamples:
        """The measured belief's current samples (the learner's, unless the demonstrations
        come after the queries)."""
        return self._measured.samples

    def iterate(
        self, *, max_queries: int, stopping: bool = True, drop_about_equal: bool = False
    ) -> Iterator[RunRecord]:
        """Ask up to ``max_queries`` queries, yielding a :class:`RunRecord` before the first
        and after each answer.

        Args:
            max_queries: the budget.
            stopping: end the run by the optimal-stopping rule (with a cost); with
                ``False`` every record still carries its query's objective and cost, so
                that stopping can be evaluated afterwards on the whole curve.
            drop_about_equal: an About Equal answer is not used, and its query is removed
                from the candidates.

        Raises:
            InputError: ``max_queries`` is not an integer >= 0, or the run was iterated
                before (raised here, before the first record).
        """
        check_positive_int("max_queries", max_queries, minimum=0)
        if self._iterated:
            raise InputError(
                "this SimulatedRun was iterated already (its records are numbered from its "
                "first query); make a new SimulatedRun for another run."
            )
        self._iterated = True
        return self._records(max_queries, stopping, drop_about_equal)

    def _records(
        self, max_queries: int, stopping: bool, drop_about_equal: bool
    ) -> Iterator[RunRecord]:
        learner, user, measured = self.learner, self.user, self._measured
        about_equal = user.choice.about_equal
        start = time.perf_counter()
        self.history.initial_alignment = learner.alignment(user.weights)
        first = self.history.initial_alignment
        if measured is not learner:
            first = measured.alignment(user.weights)
        yield RunRecord(0, first, seconds=time.perf_counter() - start)
        start = time.perf_counter()
        records = learner.iterate(
            user,
            max_queries=max_queries,
            true_weights=user.weights,
            use_answer=(lambda a: a != about_equal) if drop_about_equal else None,
            history=self.history,
            stopping=stopping,
        )
        for record in records:
            features = learner.query_set.query(record.index)
            value = record.alignment  # the learner's: its loop was given the true weights
            if measured is not learner:
                if record.used:
                    measured.update(record.index, record.answer)
                else:
                    # The measured belief is resampled even for a dropped answer, as the
                    # experiments' recorded runs were.
                    measured.samples = measured.belief.sample(
                        measured.sampler, rng=measured.rng, init=measured.samples
                    )
                value = measured.alignment(user.weights)
            yield RunRecord(
                record.number,
                value,
                record,
                wrong=user.is_wrong(features, record.answer),
                about_equal=record.answer == about_equal,
                seconds=time.perf_counter() - start,
            )
            start = time.perf_counter()
