import numpy as np
import pytest

from dempref.core.acquisition import get_acquisition
from dempref.core.choice import Weak
from dempref.core.objective import Objective
from dempref.core.search import select_query
from dempref.core.stopping import ConstantCost, InterpretabilityCost, make_cost
from dempref.errors import InputError
from dempref.learner import Learner
from dempref.learner_spec import LearnerSpec
from dempref.queries.sets import QuerySet
from dempref.users import SimulatedUser


def test_interpretability_cost_by_hand():
    f = np.array([[[1.0, 0.0, 0.5], [0.0, 0.2, 0.0]], [[0.0, 0.0, 0.0], [-0.3, 0.3, 0.1]]])
    # query 0: |psi| = (1, .2, .5): eps - 1 + .5 ; query 1: |psi| = (.3, .3, .1): eps - .3 + .3
    np.testing.assert_allclose(InterpretabilityCost(0.4)(f), [-0.1, 0.4])
    np.testing.assert_allclose(ConstantCost(0.4)(f), [0.4, 0.4])
    with pytest.raises(InputError, match="two-option"):
        InterpretabilityCost(0.1)(np.zeros((1, 3, 2)))
    with pytest.raises(InputError, match="cost_kind"):
        make_cost("time", 0.1)
    with pytest.raises(InputError, match="cost"):
        ConstantCost(-1.0)


def _learner(cost, seed=0):
    rng = np.random.default_rng(seed)
    qs = QuerySet.from_features(rng.normal(size=(30, 3)))
    return Learner.from_spec(LearnerSpec(), qs, rng=seed, cost=cost)


@pytest.mark.parametrize("margin", [-1e-6, 1e-6])
def test_stops_exactly_when_the_best_objective_is_negative(margin):
    probe = _learner(None)
    best_ig = select_query(
        probe.query_set, Objective(probe.samples, probe.choice, get_acquisition("information"))
    ).value
    learner = _learner(ConstantCost(best_ig + margin))
    user = SimulatedUser(np.array([1.0, 0.0, 0.0]), Weak(), rng=0)
    history = learner.run(user, max_queries=1)
    assert history.stopped_early == (margin > 0)
    assert len(history.records) == (0 if margin > 0 else 1)


def test_huge_cost_asks_nothing_and_budget_bounds_the_rest():
    user = SimulatedUser(np.array([1.0, 0.0, 0.0]), Weak(), rng=0)
    assert _learner(ConstantCost(1e6)).run(user, max_queries=10).records == []
    history = _learner(ConstantCost(0.0)).run(user, max_queries=3)
    assert len(history.records) == 3 and not history.stopped_early
