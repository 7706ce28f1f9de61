"""The bound objective, the random selection strategy, and the sources that take them."""

import numpy as np
import pytest

from dempref.core.acquisition import get_acquisition
from dempref.core.belief import BeliefSamples
from dempref.core.choice import Ranking, Strict, Weak
from dempref.core.objective import Objective, Selection
from dempref.core.search import select_query, select_random
from dempref.core.stopping import ConstantCost, InterpretabilityCost
from dempref.domains import make
from dempref.errors import InputError
from dempref.learner import Learner
from dempref.learner_spec import LearnerSpec
from dempref.queries.batch import random_candidates, select_batch, select_random_batch
from dempref.queries.continuous import ContinuousQueries
from dempref.queries.sets import QuerySet, QuerySource
from dempref.queries.tuples import tuple_query_set

SIMPLE = ["information", "volume", "maxmin"]
PREPARED = ["disagreement", "regret", "max-regret", "thompson"]


def by_hand(samples, features, choice, name, cost, rng):
    """Acquisition minus cost as the search computed it before the objective existed:
    the choice model's probabilities, then the acquisition's own function, then the cost."""
    acquisition = get_acquisition(name)
    params = samples.choice_params()
    log_p = choice.log_probs(samples.weights, features, **params)
    p = np.exp(log_p)
    if acquisition.evaluate is None:
        values = acquisition.score(p, log_p)
    else:
        context = acquisition.prepare(samples, np.random.default_rng(rng))
        values = acquisition.evaluate(p, log_p, features, context)
    return values - cost(features)


@pytest.mark.parametrize("name", SIMPLE + PREPARED)
@pytest.mark.parametrize(
    ("choice", "k"),
    [(Strict(beta=2.0), 2), (Weak(delta=0.6), 2), (Strict(), 3), (Ranking(), 3)],
    ids=["strict", "weak", "best-of-3", "ranking"],
)
def test_objective_is_the_acquisition_minus_the_cost(name, choice, k):
    rng = np.random.default_rng(7)
    features = rng.normal(size=(9, k, 3))
    samples = BeliefSamples(rng.normal(size=(25, 3)) * 0.6)
    cost = InterpretabilityCost(0.2, scale=2.0) if k == 2 else ConstantCost(0.05)
    objective = Objective(samples, choice, get_acquisition(name), cost, rng=11)
    expected = by_hand(samples, features, choice, name, cost, rng=11)
    got = objective(features)
    assert got.shape == (9,) and got.dtype == np.float64
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(objective.values(features) - objective.costs(features), got)
    np.testing.assert_array_equal(objective.costs(features), cost(features))
    # The float32 scan's values are the same up to float32 rounding.
    np.testing.assert_allclose(objective(features.astype(np.float32)), expected, atol=2e-5)


def test_brute_force_argmax_over_a_small_set():
    rng = np.random.default_rng(3)
    query_set = QuerySet.from_features(rng.normal(size=(15, 3)))
    samples = BeliefSamples(rng.normal(size=(30, 3)) * 0.5)
    cost = InterpretabilityCost(0.1)
    features = query_set.take(np.arange(query_set.n_queries))
    for name in ("information", "volume", "regret"):
        expected = by_hand(samples, features, Weak(), name, cost, rng=0)
        chosen = select_query(query_set, Objective(samples, Weak(), get_acquisition(name), cost))
        assert chosen.index == int(np.argmax(expected))
        assert chosen.objective == pytest.approx(expected.max(), abs=1e-12)


def test_objective_checks_its_inputs():
    with pytest.raises(InputError, match="`samples` must be a BeliefSamples"):
        Objective(np.zeros((4, 2)), Strict(), get_acquisition("information"))
    with pytest.raises(InputError, match="Random selection is a strategy of its own"):
        Objective(BeliefSamples(np.zeros((4, 2))), Strict(), "random")


# ----- random selection: the draws of the null acquisition it replaces -------------------------
@pytest.fixture(scope="module")
def pairs():
    return QuerySet.from_features(np.random.default_rng(5).normal(size=(12, 3)))  # 66 pairs


# Recorded with the former API (`select_query` / `select_batch` with the "random"
# acquisition) on the `pairs` set.
FORMER_SINGLE = [56, 31, 55, 53, 47, 44, 29, 62]
FORMER_EXCLUDED = [56, 33, 55, 54, 49, 45, 31, 62]
FORMER_STREAM = [10, 10, 53, 33, 39, 40, 47, 3, 33, 11]
FORMER_BATCH_GREEDY = [18, 33, 53, 41]
FORMER_BATCH_MEDOIDS = [53, 37, 30, 16]


def test_random_selection_draws_what_the_random_acquisition_drew(pairs):
    cost = InterpretabilityCost(0.1)
    single = [select_random(pairs, cost=cost, rng=s) for s in range(8)]
    assert [s.index for s in single] == FORMER_SINGLE
    assert [s.index for s in single] == [
        int(np.random.default_rng(s).integers(pairs.n_queries)) for s in range(8)
    ]
    for s in single:
        assert s.value == 0.0 and s.objective == -s.cost
        assert s.cost == pytest.approx(cost(pairs.query(s.index)[None])[0])
    excluded = [0, 3, 5, 7]
    allowed = np.setdiff1d(np.arange(pairs.n_queries), excluded)
    picks = [pairs.select_random(exclude=excluded, rng=s).index for s in range(8)]
    assert picks == FORMER_EXCLUDED
    assert picks == [
        int(allowed[np.random.default_rng(s).integers(len(allowed))]) for s in range(8)
    ]
    stream = np.random.default_rng(11)
    assert [select_random(pairs, exclude=[1, 2], rng=stream).index for _ in range(10)] == (
        FORMER_STREAM
    )
    with pytest.raises(InputError, match="every query"):
        select_random(pairs, exclude=range(pairs.n_queries))


def test_random_batches_draw_what_the_random_acquisition_drew(pairs):
    cost = InterpretabilityCost(0.1)

    def batch(method):
        chosen = select_random_batch(
            pairs, batch_size=4, method=method, reduced_size=10, cost=cost, exclude=[2], rng=0
        )
        return [s.index for s in chosen]

    assert batch("greedy") == FORMER_BATCH_GREEDY
    assert batch("medoids") == FORMER_BATCH_MEDOIDS
    pool = np.setdiff1d(np.arange(pairs.n_queries), [2])
    expected = np.random.default_rng(0).choice(pool, size=4, replace=False)
    np.testing.assert_array_equal(random_candidates(pairs, 4, exclude=[2], rng=0)[0], expected)


def test_random_continuous_queries_are_one_draw_of_uniform_parameters():
    domain = make("lds")
    source = ContinuousQueries(domain)
    for seed in range(3):
        selection = source.select_random(rng=seed)
        np.testing.assert_array_equal(
            source.params(selection.index),
            domain.sample_params(2, rng=np.random.default_rng(seed)),
        )


def test_the_learner_selects_at_random_without_an_objective(pairs):
    learner = Learner.from_spec(LearnerSpec(choice="strict", acquisition="random"), pairs, rng=0)
    state = learner.rng.bit_generator.state
    twin = np.random.default_rng()
    twin.bit_generator.state = state
    assert learner.select().index == select_random(pairs, rng=twin).index
    assert learner.select_batch(3)[0].value == 0.0


# ----- one objective, every source -------------------------------------------------------------
def test_every_query_source_takes_the_same_objective():
    domain = make("lds")
    rng = np.random.default_rng(2)
    trajectories = domain.batch_features(domain.sample_params(20, rng=rng))
    samples = BeliefSamples(rng.normal(size=(30, domain.d)) * 0.3)
    objective = Objective(samples, Strict(), get_acquisition("information"), ConstantCost(0.01))
    pair_set = QuerySet.from_features(trajectories)
    explicit = QuerySet.from_queries(trajectories.reshape(10, 2, -1))
    triples, _ = tuple_query_set(trajectories, 3, n_tuples=200)
    continuous = ContinuousQueries(domain, n_restarts=1, maxiter=5, max_evaluations=300)
    for source in (pair_set, explicit, triples, continuous):
        assert isinstance(source, QuerySource)
        selection = source.select(objective, rng=0)
        assert isinstance(selection, Selection)
        query = source.query(selection.index)[None]
        assert selection.value == pytest.approx(objective.values(query)[0], abs=1e-12)
        assert selection.cost == pytest.approx(0.01)
        assert selection.objective == pytest.approx(selection.value - selection.cost)
        random_pick = source.select_random(ConstantCost(0.01), rng=0)
        assert random_pick.value == 0.0 and random_pick.objective == pytest.approx(-0.01)
    batch = select_batch(pair_set, objective, batch_size=3, method="dpp")
    assert len({s.index for s in batch}) == 3
    best = select_query(pair_set, objective)
    assert select_batch(pair_set, objective, batch_size=2)[0].index == best.index
