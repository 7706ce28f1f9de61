"""The optimizer core against a concave quadratic whose maximum is known."""

import numpy as np
import pytest

from dempref.domains.optimize import (
    BudgetExhausted,
    Tracker,
    check_search_arguments,
    fd_gradient,
    fd_stencil,
    restart_points,
    run_restarts,
)
from dempref.errors import InputError

LOW, HIGH = np.zeros(3), np.ones(3)
PEAK = np.array([0.2, 0.7, 1.3])  # the last coordinate's maximum is outside: at the bound 1


def quadratic(points):
    return -np.sum((np.atleast_2d(points) - PEAK) ** 2, axis=1)


def test_the_budget_is_never_exceeded():
    tracker = Tracker(10, rollouts_per_point=3)
    tracker.charge(3)
    assert tracker.affordable() == 0
    with pytest.raises(BudgetExhausted):
        tracker.charge(1)
    assert tracker.spent == 9


def test_fd_gradient_is_the_derivative_one_sided_at_a_bound():
    x = np.array([0.5, 0.5, 1.0])  # the last coordinate at its upper bound
    plus, minus, span = fd_stencil(x, LOW, HIGH, np.full(3, 1e-4))
    assert np.all(plus <= HIGH) and np.all(minus >= LOW)
    gradient = fd_gradient(quadratic(plus), quadratic(minus), span)
    np.testing.assert_allclose(gradient, -2 * (x - PEAK), atol=1e-3)


@pytest.mark.parametrize("method", ["lbfgsb", "cmaes"])
def test_restarts_find_the_maximum_in_the_box_within_the_budget(method):
    rng = np.random.default_rng(0)
    tracker = Tracker(3_000, rollouts_per_point=1)

    def values(points):
        tracker.charge(len(points))
        result = quadratic(points)
        tracker.record(points, result)
        return result

    def value_and_gradient(x):
        plus, minus, span = fd_stencil(x, LOW, HIGH, np.full(3, 1e-5))
        result = values(np.vstack([x[None], plus, minus]))
        return float(result[0]), fd_gradient(result[1:4], result[4:], span)

    batch = rng.uniform(LOW, HIGH, size=(50, 3))
    starts = restart_points(batch, values(batch), 4, lambda n: rng.uniform(LOW, HIGH, (n, 3)), rng)
    assert len(starts) == 4
    run_restarts(
        tracker,
        starts,
        LOW,
        HIGH,
        method=method,
        maxiter=200,
        rng=rng,
        values=values,
        value_and_gradient=value_and_gradient,
    )
    assert tracker.spent <= 3_000
    atol = 1e-3 if method == "lbfgsb" else 2e-2  # CMA-ES stops once it stagnates
    np.testing.assert_allclose(tracker.best_point, [0.2, 0.7, 1.0], atol=atol)
    assert tracker.best_value == pytest.approx(-(0.3**2), abs=1e-3)


def test_search_arguments_are_checked_with_the_argument_named():
    assert check_search_arguments(2, 10, None, None, 1e-5) == 20_000
    with pytest.raises(InputError, match="fd_step"):
        check_search_arguments(2, 10, 100, None, 0.7)
