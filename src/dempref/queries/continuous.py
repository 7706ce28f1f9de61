r"""Continuous query optimization: each query's trajectories optimized anew.

Instead of scanning a precomputed set of queries, the ``K`` trajectories of a
query are chosen jointly, as one vector of ``K · n_params`` trajectory
parameters inside the domain's box, to maximize the acquisition value minus
the cost under the current belief samples, an
:class:`~dempref.core.objective.Objective` (the DemPref paper's appendix
*Comparison of Information Gain and Volume Removal without Query Space
Discretization*, and the continuous search of Sadigh et al. 2017):

.. math::
    (\theta_1, \dots, \theta_K)^* = \arg\max_{\theta_k \in [\ell, u]}
    f\big(\Phi(\theta_1), \dots, \Phi(\theta_K); \Omega\big) - c(Q)

with ``f`` the acquisition (information gain, eq. (IG2), or volume removal,
eq. (VR2)) over the belief samples ``Ω``. The random baseline,
:func:`random_query`, draws the parameters uniformly in the box instead.

The search is the one of :mod:`dempref.domains.trajopt`:

1. ``n_random`` random trajectories are rolled out in one ``batch_features``
   call and their pairs (``K = 2``; random ``K``-tuples otherwise) scored as
   candidate queries.
2. ``n_restarts`` local searches start from the best candidates (half of them)
   and from random ones: L-BFGS-B for smooth domains (LDS, Driver), whose
   finite-difference gradient perturbs one parameter of one trajectory at a
   time, so the ``K + 2Kp`` trajectories of a gradient are one
   ``batch_features`` call and its ``2Kp + 1`` queries one call of the
   objective; CMA-ES, gradient-free, for the others (Tosser, Lunar Lander,
   Fetch), each generation of queries one ``batch_features`` and one call of
   the objective.

The budget counts rolled-out trajectories (``max_evaluations``, default
:data:`DEFAULT_QUERY_EVALUATIONS`) and is never exceeded; the best query
evaluated anywhere is returned, so the result is never worse than the best
random candidate. The maximum found is a lower bound of the true maximum, so
the optimal-stopping rule (Theorem 3) may stop slightly early.

:class:`ContinuousQueries` is a :class:`dempref.queries.sets.QuerySource`: the
learner asks it for the best query, it optimizes one, keeps it, and returns a
:class:`dempref.core.search.Selection` naming it, so
``Learner.from_spec(spec, ContinuousQueries(domain))`` runs Algorithm 1 with
continuous queries.

References:
    Bıyık et al., *Learning Reward Functions from Diverse Sources of Human
    Feedback*, IJRR 2022, appendix (continuous trajectory optimization for
    active query generation; LDS, Driver, Tosser).
    Sadigh, Dragan, Sastry, Seshia. *Active Preference-Based Learning of
    Reward Functions*, RSS 2017.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from dempref.core.objective import Objective, Selection
from dempref.core.stopping import ConstantCost, CostFunction
from dempref.domains.base import Domain
from dempref.domains.optimize import (
    FD_STEP,
    Tracker,
    check_search_arguments,
    fd_gradient,
    fd_stencil,
    resolve_method,
    restart_points,
    run_restarts,
)
from dempref.errors import InputError
from dempref.queries.sets import QuerySet, trajectory_pairs
from dempref.util._checks import check_positive_int
from dempref.util.seeding import RngLike, as_generator

DEFAULT_QUERY_EVALUATIONS = 10_000
"""Default budget of rolled-out trajectories per optimized query."""

_MAX_CANDIDATES = 5_000  # candidate queries scored from the random trajectories


class OptimizedQuery(NamedTuple):
    """The result of :func:`optimize_query`; unpacks as ``params, features, value``.

    Attributes:
        params: ``(K, n_params)`` the options' trajectory parameters.
        features: ``(K, d)`` their features.
        value: the acquisition value of the query (bits for information gain),
            without the cost; 0 for a random query (:func:`random_query`).
    """

    params: np.ndarray
    features: np.ndarray
    value: float


def _check_dimension(objective: Objective, d: int) -> None:
    if objective.d != d:
        raise InputError(
            f"belief samples have d = {objective.d} but the domain has d = {d} features."
        )


def _candidate_options(n_trajectories: int, n_options: int, rng: np.random.Generator) -> np.ndarray:
    """Option indices ``(n, K)`` of candidate queries over a random trajectory set: all
    pairs when there are at most 5,000, else 5,000 (at most) random ``K``-tuples."""
    if n_options == 2 and n_trajectories * (n_trajectories - 1) // 2 <= _MAX_CANDIDATES:
        return trajectory_pairs(n_trajectories, max_pairs=None)
    n = min(_MAX_CANDIDATES, 4 * n_trajectories * n_options)
    keys = rng.random((n, n_trajectories))
    return np.argpartition(keys, n_options - 1, axis=1)[:, :n_options]


def optimize_query(
    domain: Domain,
    objective: Objective,
    *,
    n_options: int = 2,
    n_restarts: int = 4,
    method: str = "auto",
    maxiter: int = 100,
    max_evaluations: int | None = DEFAULT_QUERY_EVALUATIONS,
    n_random: int = 64,
    fd_step: float = FD_STEP,
    rng: RngLike = None,
) -> OptimizedQuery:
    r"""The query of ``n_options`` trajectories maximizing ``objective`` (value minus cost).

    .. math:: \max_{\theta_1..\theta_K \in [\ell, u]} f(\Phi(\theta_1), \dots,
        \Phi(\theta_K); \Omega) - c(Q)

    Args:
        domain: the domain whose trajectories form the query.
        objective: the :class:`~dempref.core.objective.Objective` (belief samples,
            choice model, acquisition and cost) of this selection; ``Weak``
            needs ``n_options = 2``.
        n_options: ``K``, trajectories per query.
        n_restarts: local searches (0: the best random candidate).
        method: ``"auto"``, ``"lbfgsb"`` or ``"cmaes"`` (see :mod:`dempref.domains.trajopt`).
        maxiter: iterations (L-BFGS-B) or generations (CMA-ES) per restart.
        max_evaluations: the most trajectories rolled out in all (``None``:
            :data:`DEFAULT_QUERY_EVALUATIONS`); never exceeded.
        n_random: random trajectories whose pairs (or ``K``-tuples) are the
            first candidates (capped by the budget).
        fd_step: finite-difference step as a fraction of each parameter's range.
        rng: Generator or seed of the search; the same seed gives the same query.

    Returns:
        An :class:`OptimizedQuery` ``(params (K, n_params), features (K, d), value)``.

    Raises:
        InputError: if the choice model cannot ask ``n_options`` options, the
            samples do not match the domain's features, or an argument is out
            of range.
    """
    n_options = check_positive_int("n_options", n_options, minimum=2)
    objective.choice.check_options(n_options)
    _check_dimension(objective, domain.d)
    budget = check_search_arguments(n_restarts, maxiter, max_evaluations, n_random, fd_step)
    if budget < n_options:
        raise InputError(
            f"`max_evaluations` must allow at least one query of {n_options} trajectories; "
            f"got {budget}."
        )
    resolved = resolve_method(domain, method)
    generator = as_generator(rng)
    n_params, k = domain.n_params, n_options
    low, high = (np.tile(b, k) for b in domain.bounds)
    step = fd_step * (high - low)
    tracker = Tracker(budget, rollouts_per_point=k)

    def values(points: np.ndarray) -> np.ndarray:
        tracker.charge(len(points))
        features = domain.batch_features(points.reshape(-1, n_params))
        result = objective(features.reshape(len(points), k, -1))
        tracker.record(points, result)
        return result

    def value_and_gradient(x: np.ndarray) -> tuple[float, np.ndarray]:
        # Coordinate i of x belongs to option i // n_params: its perturbed points change
        # that one trajectory, so 2D trajectories (not 2DK) are rolled out beside the K.
        n = len(x)
        option = np.arange(n) // n_params
        plus, minus, span = fd_stencil(x, low, high, step)
        moved = np.vstack([plus, minus]).reshape(2 * n, k, n_params)
        moved = moved[np.arange(2 * n), np.tile(option, 2)]
        tracker.charge_rollouts(k + 2 * n)
        features = domain.batch_features(np.vstack([x.reshape(k, n_params), moved]))
        base, moved_features = features[:k], features[k:]
        queries = np.repeat(base[None], 1 + 2 * n, axis=0)
        queries[1 + np.arange(2 * n), np.tile(option, 2)] = moved_features
        result = objective(queries)
        tracker.record(np.vstack([x[None], plus, minus]), result)
        return float(result[0]), fd_gradient(result[1 : n + 1], result[n + 1 :], span)

    n_trajectories = max(k, min(n_random, budget))
    trajectories = domain.sample_params(n_trajectories, rng=generator)
    tracker.charge_rollouts(n_trajectories)
    features = domain.batch_features(trajectories)
    options = _candidate_options(n_trajectories, k, generator)
    candidate_points = trajectories[options].reshape(len(options), k * n_params)
    candidate_values = objective(features[options])
    tracker.record(candidate_points, candidate_values)
    starts = restart_points(
        candidate_points,
        candidate_values,
        n_restarts,
        lambda n: domain.sample_params(n * k, rng=generator).reshape(n, k * n_params),
        generator,
    )
    run_restarts(
        tracker,
        starts,
        low,
        high,
        method=resolved,
        maxiter=maxiter,
        rng=generator,
        values=values,
        value_and_gradient=value_and_gradient,
    )
    params = np.clip(tracker.best_point, low, high).reshape(k, n_params)
    best_features = domain.batch_features(params)
    value = float(objective.values(best_features[None])[0])
    return OptimizedQuery(params, best_features, value)


def random_query(domain: Domain, *, n_options: int = 2, rng: RngLike = None) -> OptimizedQuery:
    """The random baseline: ``n_options`` trajectories with parameters uniform in the
    domain's box (one ``sample_params`` draw of ``rng``), value 0."""
    n_options = check_positive_int("n_options", n_options, minimum=2)
    params = domain.sample_params(n_options, rng=as_generator(rng))
    return OptimizedQuery(params, domain.batch_features(params), 0.0)


class ContinuousQueries:
    """A :class:`~dempref.queries.sets.QuerySource` that optimizes every query anew.

    Each :meth:`select` runs :func:`optimize_query` under the current belief,
    appends the query (parameters and features) to a growing list and returns
    a :class:`~dempref.core.search.Selection` whose ``index`` names it in
    :meth:`query`, :meth:`options` and :meth:`params`. Option ``j`` of query
    ``i`` is trajectory ``i * K + j`` of :attr:`trajectory_features`.

    Args:
        domain: the domain whose trajectories form the queries.
        n_options: ``K``, trajectories per query (2 for weak queries).
        n_restarts, method, maxiter, max_evaluations, n_random, fd_step: the
            search settings of :func:`optimize_query`.

    Example:
        ``Learner.from_spec(LearnerSpec(choice="strict"), ContinuousQueries(make("lds")),
        rng=0)`` runs Algorithm 1 with continuous queries.
    """

    def __init__(
        self,
        domain: Domain,
        *,
        n_options: int = 2,
        n_restarts: int = 4,
        method: str = "auto",
        maxiter: int = 100,
        max_evaluations: int | None = DEFAULT_QUERY_EVALUATIONS,
        n_random: int = 64,
        fd_step: float = FD_STEP,
    ) -> None:
        self.domain = domain
        self._n_options = check_positive_int("n_options", n_options, minimum=2)
        check_search_arguments(n_restarts, maxiter, max_evaluations, n_random, fd_step)
        resolve_method(domain, method)
        self.settings: dict[str, Any] = {
            "n_restarts": n_restarts,
            "method": method,
            "maxiter": maxiter,
            "max_evaluations": max_evaluations,
            "n_random": n_random,
            "fd_step": fd_step,
        }
        self._params: list[np.ndarray] = []
        self._features: list[np.ndarray] = []

    # ----- the QuerySource protocol -------------------------------------------------------
    @property
    def n_options(self) -> int:
        """Options per query ``K``."""
        return self._n_options

    @property
    def d(self) -> int:
        """Feature dimension."""
        return self.domain.d

    @property
    def n_queries(self) -> int:
        """Queries optimized so far."""
        return len(self._features)

    def __len__(self) -> int:
        return self.n_queries

    @property
    def trajectory_features(self) -> np.ndarray:
        """Features of every option of every query so far, ``(n_queries * K, d)``."""
        if not self._features:
            return np.zeros((0, self.d))
        return np.concatenate(self._features)

    def reference_trajectories(self, n: int, *, rng: RngLike = None) -> np.ndarray:
        """Features ``(n, d)`` of ``n`` random trajectories of the domain (parameters uniform
        in its box, drawn with ``rng``): what a demonstration is compared with."""
        check_positive_int("n", n)
        return self.domain.batch_features(self.domain.sample_params(n, rng=rng))

    @property
    def trajectory_params(self) -> np.ndarray:
        """Parameters of every option of every query so far, ``(n_queries * K, n_params)``."""
        if not self._params:
            return np.zeros((0, self.domain.n_params))
        return np.concatenate(self._params)

    def _check_index(self, index: int) -> int:
        if not 0 <= index < self.n_queries:
            raise InputError(
                f"query index {index} out of range: {self.n_queries} queries have been "
                "optimized so far (call `select` to optimize one)."
            )
        return int(index)

    def query(self, index: int) -> np.ndarray:
        """Features of query ``index``, ``(K, d)``."""
        return self._features[self._check_index(index)].copy()

    def params(self, index: int) -> np.ndarray:
        """Trajectory parameters of query ``index``, ``(K, n_params)`` (to roll out or show)."""
        return self._params[self._check_index(index)].copy()

    def options(self, index: int) -> tuple[int, ...]:
        """Trajectory indices of a query's options (into :attr:`trajectory_features`)."""
        k = self.n_options
        start = self._check_index(index) * k
        return tuple(range(start, start + k))

    def select(
        self,
        objective: Objective,
        *,
        exclude: Sequence[int] | None = None,
        rng: RngLike = None,
        n_threads: int | None = None,
    ) -> Selection:
        """Optimize a new query maximizing ``objective``, keep it, and return its selection.

        Args:
            objective: the :class:`~dempref.core.objective.Objective` of this selection.
            exclude: ignored: every optimized query is a new one (accepted for
                the :class:`~dempref.queries.sets.QuerySource` protocol).
            rng: Generator or seed of the search.
            n_threads: ignored (the domain's rollouts use its own threads; accepted
                for the protocol).

        Returns:
            A :class:`~dempref.core.objective.Selection` whose ``index`` is the new
            query's (``n_queries - 1``).
        """
        params, features, value = optimize_query(
            self.domain, objective, n_options=self.n_options, rng=rng, **self.settings
        )
        return self._keep(params, features, value, objective.cost)

    def select_random(
        self,
        cost: CostFunction | None = None,
        *,
        exclude: Sequence[int] | None = None,
        rng: RngLike = None,
    ) -> Selection:
        """A new query of uniform random trajectories (:func:`random_query`), kept; value 0.

        ``exclude`` is ignored, as for :meth:`select`.
        """
        params, features, value = random_query(self.domain, n_options=self.n_options, rng=rng)
        return self._keep(params, features, value, cost or ConstantCost(0.0))

    def _keep(
        self, params: np.ndarray, features: np.ndarray, value: float, cost: CostFunction
    ) -> Selection:
        query_cost = float(cost(features[None])[0])
        self._params.append(params)
        self._features.append(features)
        return Selection(self.n_queries - 1, value, query_cost, value - query_cost)

    # ----- export ---------------------------------------------------------------------------
    def to_query_set(self) -> QuerySet:
        """The queries so far as an explicit :class:`~dempref.queries.sets.QuerySet`, with
        parameters and feature names (to save with :meth:`QuerySet.save`)."""
        if not self._features:
            raise InputError("no query has been optimized yet; call `select` first.")
        return QuerySet.from_queries(
            np.stack(self._features),
            params=np.stack(self._params),
            names=self.domain.feature_names,
            metadata={"domain": self.domain.name, "source": "continuous"},
        )
