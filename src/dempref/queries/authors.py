r"""The query sources of the authors' demonstrations experiment (H1, H2).

The authors' code made each two-option query afresh under the current belief
samples, with no query set:

* **Driver** (:class:`AuthorsDriverQueries`): one uniformly random start over 68
  values (both cars' initial states, the other car's 10 controls shared by the two
  options, each option's 10 robot controls), then SciPy's L-BFGS-B maximizing
  their volume-removal objective of the hinge choice model,

  .. math:: \min\Big(\tfrac{1}{M}\sum_{w} 1 - \min(1, e^{\beta\,\Delta\cdot w}),\;
      \tfrac{1}{M}\sum_{w} 1 - \min(1, e^{-\beta\,\Delta\cdot w})\Big),
      \qquad \Delta = \Phi_0 - \Phi_1,\ \beta = 5,

  over the belief samples ``w``. The gradient is exact (through the Euler
  dynamics, :func:`dempref.domains.paper_driver.rollout_vjp`), as theirs was.
* **Lunar Lander and Fetch** (:class:`RandomFreshQueries`): their objective put the
  samples' *mean* inside the exponential, ``min(1 - min(1, e^{β m}), 1 - min(1,
  e^{-β m}))`` with ``m`` the mean of ``Δ·w``, which is 0 for every query (one of the
  two terms is always 0), so their optimizer returned its random start: two
  trajectories with parameters uniform in the box, drawn afresh for every query.

Both are :class:`~dempref.queries.sets.QuerySource` objects (subclasses of
:class:`~dempref.queries.continuous.ContinuousQueries`, which keeps every query asked):
``Learner.from_spec(spec, authors_queries(make("driver", features="paper")))``. They use
the belief samples of the objective the learner passes, and ignore its
acquisition function (the authors' objective is fixed); its cost is subtracted
from the reported value as for any source.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from dempref.core.objective import Objective, Selection
from dempref.domains.base import Domain
from dempref.errors import InputError
from dempref.queries.continuous import ContinuousQueries, OptimizedQuery, random_query
from dempref.util.seeding import RngLike, as_generator

AUTHORS_BETA = 5.0
"""The rationality inside the authors' volume-removal objective (and their learner)."""

N_QUERY_VALUES = 68
"""Free values of an authors' Driver query: 8 initial-state values, 20 other-car
controls and 20 robot controls per option."""


def _driver_layout(domain: Domain) -> tuple[int, int]:
    from dempref.domains.paper_driver import N_SCENARIO, QUERY_HORIZON

    if domain.key != "driver@paper":
        raise InputError(
            f"the authors' optimized queries are Driver's with its paper feature map "
            f"(make('driver', features='paper')); got domain {domain.key!r}."
        )
    return N_SCENARIO, QUERY_HORIZON


def driver_query_params(z: np.ndarray, domain: Domain) -> np.ndarray:
    """The two options' parameter vectors ``(2, 48)`` of a query's 68 values ``z``
    (scenario shared, then option 0's and option 1's robot controls)."""
    n_scenario, horizon = _driver_layout(domain)
    scenario = z[:n_scenario]
    controls = z[n_scenario:].reshape(2, 2 * horizon)
    return np.stack([np.concatenate([scenario, c]) for c in controls])


def hinge_volume_removal(
    delta_features: np.ndarray, weights: np.ndarray, beta: float = AUTHORS_BETA
) -> tuple[float, np.ndarray]:
    r"""The authors' volume-removal objective of a two-option query and its gradient.

    .. math:: V(\Delta) = \min\big(\overline{1 - \min(1, e^{\beta \Delta \cdot w})},\
        \overline{1 - \min(1, e^{-\beta \Delta \cdot w})}\big)

    (means over the samples ``w``; at a tie the first term's gradient is taken).

    Args:
        delta_features: ``(d,)`` ``Φ_0 - Φ_1``.
        weights: ``(M, d)`` belief samples.
        beta: the rationality inside the objective.

    Returns:
        ``(value, gradient (d,))``; the value lies in ``[0, 1/2]``.
    """
    a = weights @ delta_features
    down = np.exp(beta * np.minimum(a, 0.0))  # min(1, e^{β a})
    up = np.exp(-beta * np.maximum(a, 0.0))  # min(1, e^{-β a})
    first, second = float(np.mean(1.0 - down)), float(np.mean(1.0 - up))
    if first <= second:
        grad = (-beta * (down * (a < 0))) @ weights / len(a)
        return first, grad
    grad = (beta * (up * (a > 0))) @ weights / len(a)
    return second, grad


def driver_query_objective(
    z: np.ndarray, domain: Domain, weights: np.ndarray, beta: float = AUTHORS_BETA
) -> tuple[float, np.ndarray]:
    """The authors' objective of a Driver query's 68 values ``z`` and its exact gradient
    ``(68,)`` (through both cars' Euler rollouts)."""
    from dempref.domains.paper_driver import (
        car_rollout,
        paper_step_terms,
        paper_step_terms_vjp,
        rollout_vjp,
    )

    n_scenario, horizon = _driver_layout(domain)
    robot_start, other_start = z[0:4], z[4:8]
    other_controls = z[8:n_scenario].reshape(1, horizon, 2)
    robot_controls = z[n_scenario:].reshape(2, horizon, 2)
    robot = car_rollout(np.tile(robot_start, (2, 1)), robot_controls)
    other = car_rollout(other_start[None], other_controls)
    scored = slice(0, horizon)  # s_0 .. s_9, as the query trajectories are scored
    others = np.broadcast_to(other[:, scored], robot[:, scored].shape)
    features = paper_step_terms(robot[:, scored], others).sum(axis=1)  # (2, 4)
    value, grad = hinge_volume_removal(features[0] - features[1], weights, beta)
    signs = np.array([1.0, -1.0])[:, None, None]
    per_state = np.broadcast_to(signs * grad, (2, horizon, 4))
    robot_grads = np.zeros(robot.shape)
    other_grads = np.zeros((1, horizon + 1, 4))
    robot_grads[:, scored], from_other = paper_step_terms_vjp(robot[:, scored], others, per_state)
    other_grads[0, scored] = from_other.sum(axis=0)
    d_robot_start, d_robot_controls = rollout_vjp(robot, robot_controls, robot_grads)
    d_other_start, d_other_controls = rollout_vjp(other, other_controls, other_grads)
    gradient = np.concatenate(
        [
            d_robot_start.sum(axis=0),
            d_other_start[0],
            d_other_controls.ravel(),
            d_robot_controls.ravel(),
        ]
    )
    return value, gradient


def optimize_driver_query(
    domain: Domain, weights: Any, *, beta: float = AUTHORS_BETA, rng: RngLike = None
) -> OptimizedQuery:
    """The authors' optimized Driver query under belief samples ``weights`` ``(M, 4)``:
    L-BFGS-B (SciPy's defaults) from one uniformly random start over the 68 values."""
    from scipy.optimize import minimize

    weights = np.asarray(weights, dtype=np.float64)
    if weights.ndim != 2 or weights.shape[1] != domain.d or len(weights) == 0:
        raise InputError(
            f"`weights` must be belief samples of shape (M, {domain.d}); got {weights.shape}."
        )
    n_scenario, horizon = _driver_layout(domain)
    low, high = domain.bounds
    z_low = np.concatenate([low[:n_scenario], np.tile(low[n_scenario:], 2)])
    z_high = np.concatenate([high[:n_scenario], np.tile(high[n_scenario:], 2)])
    start = as_generator(rng).uniform(z_low, z_high)

    def negative(z: np.ndarray) -> tuple[float, np.ndarray]:
        value, grad = driver_query_objective(z, domain, weights, beta)
        return -value, -grad

    result = minimize(
        negative, start, jac=True, method="L-BFGS-B", bounds=list(zip(z_low, z_high, strict=True))
    )
    z = np.clip(result.x, z_low, z_high)
    params = driver_query_params(z, domain)
    features = domain.batch_features(params)
    value, _ = hinge_volume_removal(features[0] - features[1], weights, beta)
    return OptimizedQuery(params, features, value)


class AuthorsDriverQueries(ContinuousQueries):
    """The authors' Driver queries (``make("driver", features="paper")``): each optimized
    afresh by :func:`optimize_driver_query` under the belief samples.

    Option ``j`` of query ``i`` is trajectory ``2 i + j``; both options share the
    scenario (both cars' initial states and the other car's controls).

    Args:
        domain: the paper Driver.
        beta: the rationality inside the objective (the authors': 5).
    """

    def __init__(self, domain: Domain, *, beta: float = AUTHORS_BETA) -> None:
        _driver_layout(domain)
        if not (np.isfinite(beta) and beta > 0):
            raise InputError(f"`beta` must be a positive number; got {beta!r}.")
        super().__init__(domain)
        self.beta = float(beta)

    def select(
        self,
        objective: Objective,
        *,
        exclude: Sequence[int] | None = None,
        rng: RngLike = None,
        n_threads: int | None = None,
    ) -> Selection:
        """Optimize a query under ``objective``'s belief samples (its acquisition is not
        used), keep it, and return its selection (value: the authors' objective)."""
        params, features, value = optimize_driver_query(
            self.domain, objective.samples.weights, beta=self.beta, rng=rng
        )
        return self._keep(params, features, value, objective.cost)


class RandomFreshQueries(ContinuousQueries):
    """Queries of two trajectories with parameters uniform in the box, drawn afresh
    each time: what the authors' query optimizer returned on Lunar Lander and Fetch
    (its objective was 0 everywhere). ``select`` and ``select_random`` both draw one."""

    def select(
        self,
        objective: Objective,
        *,
        exclude: Sequence[int] | None = None,
        rng: RngLike = None,
        n_threads: int | None = None,
    ) -> Selection:
        """A fresh random query (value 0), kept; ``objective`` gives only the cost."""
        params, features, value = random_query(self.domain, n_options=self.n_options, rng=rng)
        return self._keep(params, features, value, objective.cost)


def authors_queries(domain: Domain) -> ContinuousQueries:
    """The query source of the authors' code for ``domain`` (a ``features="paper"``
    Driver, Lunar Lander or Fetch; see the module docstring).

    Raises:
        InputError: for a domain whose authors' queries are not known.
    """
    kind = domain.authors_queries
    if kind == "optimized":
        return AuthorsDriverQueries(domain)
    if kind == "random":
        return RandomFreshQueries(domain)
    raise InputError(
        f"domain {domain.key!r} has no query source of the authors' demonstrations code; "
        "driver, lunar_lander and fetch have one with features='paper'."
    )
