"""Continuous query optimization and the ContinuousQueries query source."""

import numpy as np
import pytest

from dempref.core.acquisition import get_acquisition
from dempref.core.belief import Belief, BeliefSamples, SamplerSettings
from dempref.core.choice import Strict, Weak
from dempref.core.objective import Objective
from dempref.core.search import select_query
from dempref.core.stopping import InterpretabilityCost
from dempref.domains import make
from dempref.errors import InputError
from dempref.learner import Learner
from dempref.learner_spec import LearnerSpec
from dempref.queries.continuous import ContinuousQueries, optimize_query
from dempref.queries.sets import QuerySet
from dempref.users import SimulatedUser

INFORMATION = get_acquisition("information")
VOLUME = get_acquisition("volume")
FAST = {"n_restarts": 2, "max_evaluations": 2_000, "n_random": 32}


@pytest.fixture(scope="module")
def domains():
    return {name: make(name) for name in ("lds", "driver")}


@pytest.fixture(scope="module")
def beliefs(domains):
    """Belief samples after a few answers, so that queries are not all equally good."""
    out = {}
    for name, domain in domains.items():
        rng = np.random.default_rng(0)
        belief = Belief(domain.d, Weak())
        user = SimulatedUser.random(domain.d, Weak(), rng=1)
        features = domain.batch_features(domain.sample_params(8, rng=rng)).reshape(4, 2, -1)
        for query in features:
            belief = belief.with_answer(query, user(query))
        out[name] = belief.sample(SamplerSettings(n_samples=50, n_chains=25), rng=2)
    return out


def random_set_objective(domain, samples, choice, acquisition, n_trajectories, rng):
    """The best value of a discrete set of random queries built from ``n_trajectories``."""
    params = domain.sample_params(n_trajectories, rng=rng)
    queries = domain.batch_features(params).reshape(n_trajectories // 2, 2, -1)
    return select_query(
        QuerySet.from_queries(queries), Objective(samples, choice, acquisition)
    ).value


@pytest.mark.parametrize("name", ["lds", "driver"])
@pytest.mark.parametrize("choice", [Strict(), Weak()], ids=["strict", "weak"])
def test_optimized_query_beats_a_random_set_of_the_same_budget(domains, beliefs, name, choice):
    domain, samples = domains[name], beliefs[name]
    params, features, value = optimize_query(
        domain, Objective(samples, choice, INFORMATION), rng=0, **FAST
    )
    baseline = random_set_objective(domain, samples, choice, INFORMATION, 2_000, rng=5)
    assert value >= baseline
    assert params.shape == (2, domain.n_params) and features.shape == (2, domain.d)
    low, high = domain.bounds
    assert np.all(params >= low) and np.all(params <= high)
    np.testing.assert_allclose(features, domain.batch_features(params), atol=1e-12)
    assert value == pytest.approx(Objective(samples, choice, INFORMATION).values(features[None])[0])


def test_the_search_improves_on_its_starting_point(domains, beliefs):
    domain, samples = domains["lds"], beliefs["lds"]
    for acquisition in (INFORMATION, VOLUME):
        start = optimize_query(domain, Objective(samples, Weak(), acquisition), rng=3, n_restarts=0)
        refined = optimize_query(domain, Objective(samples, Weak(), acquisition), rng=3, **FAST)
        assert refined.value >= start.value
    start = optimize_query(domain, Objective(samples, Weak(), INFORMATION), rng=3, n_restarts=0)
    refined = optimize_query(domain, Objective(samples, Weak(), INFORMATION), rng=3, **FAST)
    assert refined.value > start.value + 1e-3


def test_information_gain_queries_beat_random_ones(domains, beliefs):
    domain, samples = domains["driver"], beliefs["driver"]
    optimized = optimize_query(domain, Objective(samples, Strict(), INFORMATION), rng=1, **FAST)
    random_queries = domain.batch_features(domain.sample_params(400, rng=2)).reshape(200, 2, -1)
    random_values = Objective(samples, Strict(), INFORMATION).values(random_queries)
    assert optimized.value > random_values.max()
    assert optimized.value > 1.5 * random_values.mean()


def test_gradient_free_search_and_more_options(domains, beliefs):
    domain, samples = domains["lds"], beliefs["lds"]
    for n_options in (2, 3):
        start = optimize_query(
            domain,
            Objective(samples, Strict(), INFORMATION),
            n_options=n_options,
            n_restarts=0,
            rng=4,
        )
        result = optimize_query(
            domain,
            Objective(samples, Strict(), INFORMATION),
            n_options=n_options,
            method="cmaes",
            rng=4,
            **FAST,
        )
        assert result.params.shape == (n_options, domain.n_params)
        assert result.value >= start.value


def test_same_seed_same_query(domains, beliefs):
    domain, samples = domains["driver"], beliefs["driver"]
    a = optimize_query(domain, Objective(samples, Weak(), INFORMATION), rng=9, **FAST)
    b = optimize_query(domain, Objective(samples, Weak(), INFORMATION), rng=9, **FAST)
    np.testing.assert_array_equal(a.params, b.params)
    assert a.value == b.value


def test_cost_enters_the_objective(domains, beliefs):
    domain, samples = domains["lds"], beliefs["lds"]
    cost = InterpretabilityCost(0.1)
    source = ContinuousQueries(domain, **FAST)
    selection = source.select(Objective(samples, Weak(), INFORMATION, cost), rng=0)
    query = source.query(selection.index)
    assert selection.cost == pytest.approx(cost(query[None])[0])
    assert selection.objective == pytest.approx(selection.value - selection.cost)


def test_continuous_queries_is_a_growing_query_source(domains, beliefs):
    domain, samples = domains["lds"], beliefs["lds"]
    source = ContinuousQueries(domain, **FAST)
    assert source.n_options == 2 and source.d == 6 and len(source) == 0
    assert source.trajectory_features.shape == (0, 6)
    for i in range(2):
        selection = source.select(Objective(samples, Weak(), INFORMATION), exclude=[0], rng=i)
        assert selection.index == i
    assert source.trajectory_features.shape == (4, 6)
    assert source.trajectory_params.shape == (4, domain.n_params)
    assert source.options(1) == (2, 3)
    np.testing.assert_array_equal(source.query(1), source.trajectory_features[2:4])
    np.testing.assert_allclose(source.query(1), domain.batch_features(source.params(1)))
    saved = source.to_query_set()
    assert saved.n_queries == 2 and saved.names == domain.feature_names
    with pytest.raises(InputError, match="query index 2 out of range: 2 queries"):
        source.query(2)


def test_random_selection_gives_uniform_random_queries(domains):
    domain = domains["driver"]
    source = ContinuousQueries(domain)
    selections = [source.select_random(rng=s) for s in range(200)]
    assert all(s.value == 0.0 and s.objective == 0.0 for s in selections)
    params = source.trajectory_params
    low, high = domain.bounds
    assert np.all(params >= low) and np.all(params <= high)
    # Uniform in the box: each coordinate's mean near the centre, std near width / sqrt(12).
    np.testing.assert_allclose(params.mean(axis=0), (low + high) / 2, atol=0.15)
    np.testing.assert_allclose(params.std(axis=0), (high - low) / np.sqrt(12), rtol=0.15)
    np.testing.assert_array_equal(
        source.params(0), domain.sample_params(2, rng=np.random.default_rng(0))
    )


def test_learner_runs_with_continuous_queries_and_learns(domains):
    domain = domains["lds"]
    spec = LearnerSpec(n_samples=50, n_chains=25, burn_in=200)
    before, after = [], []
    for seed in range(3):
        user = SimulatedUser.random(domain.d, Weak(), rng=100 + seed)
        source = ContinuousQueries(domain, **FAST)
        learner = Learner.from_spec(spec, source, rng=seed)
        history = learner.run(user, max_queries=5, true_weights=user.weights)
        assert len(history.records) == 5 and len(source) == 5
        assert [r.index for r in history.records] == list(range(5))
        assert history.records[-1].options == (8, 9)
        assert learner.belief.n_answers == 5
        before.append(history.alignments[0])
        after.append(history.alignments[-1])
    assert np.mean(after) > np.mean(before) + 0.3


def test_errors_have_clear_messages(domains, beliefs):
    domain, samples = domains["lds"], beliefs["lds"]
    with pytest.raises(InputError, match=r"weak queries have exactly K = 2 options.*got K = 3"):
        optimize_query(domain, Objective(samples, Weak(), INFORMATION), n_options=3)
    with pytest.raises(InputError, match="weak queries have exactly K = 2"):
        Learner.from_spec(LearnerSpec(), ContinuousQueries(domain, n_options=3), rng=0)
    with pytest.raises(InputError, match="`n_options` must be an integer >= 2"):
        ContinuousQueries(domain, n_options=1)
    wrong_d = BeliefSamples(weights=np.zeros((10, 4)))
    with pytest.raises(InputError, match="belief samples have d = 4 but the domain has d = 6"):
        optimize_query(domain, Objective(wrong_d, Strict(), INFORMATION))
    with pytest.raises(InputError, match="`samples` must be a BeliefSamples"):
        Objective(np.zeros((10, 6)), Strict(), INFORMATION)
    with pytest.raises(InputError, match="`method` must be one of"):
        ContinuousQueries(domain, method="adam")
    with pytest.raises(InputError, match="`max_evaluations` must allow at least one query of 3"):
        optimize_query(
            domain, Objective(samples, Strict(), INFORMATION), n_options=3, max_evaluations=2
        )
    with pytest.raises(InputError, match="no query has been optimized yet"):
        ContinuousQueries(domain).to_query_set()


def test_acquisitions_with_a_per_selection_context_work_continuously():
    from dempref.core.acquisition import get_acquisition
    from dempref.core.belief import BeliefSamples
    from dempref.core.choice import Strict
    from dempref.domains import make
    from dempref.queries.continuous import optimize_query

    samples = BeliefSamples(np.random.default_rng(0).normal(size=(20, 6)) * 0.4)
    for name in ("thompson", "regret", "disagreement"):
        found = optimize_query(
            make("lds"),
            Objective(samples, Strict(), get_acquisition(name), rng=0),
            n_restarts=1,
            max_evaluations=400,
            rng=0,
        )
        assert np.isfinite(found.value) and found.params.shape == (2, 15)
