"""Trajectory optimization: the trajectory a reward prefers, and the best of a set."""

import numpy as np
import pytest

from dempref.domains import make
from dempref.domains.lds import LDS
from dempref.domains.trajopt import best_in_set, optimize_trajectory
from dempref.errors import InputError
from dempref.util.seeding import unit_sphere


class RoughLDS(LDS):
    """LDS that declares itself non-smooth, so that ``method="auto"`` picks CMA-ES."""

    smooth = False


@pytest.fixture(scope="module")
def domains():
    return {name: make(name) for name in ("lds", "driver")}


@pytest.fixture(scope="module")
def random_features(domains):
    return {
        name: domain.batch_features(domain.sample_params(10_000, rng=123))
        for name, domain in domains.items()
    }


@pytest.mark.parametrize("name", ["lds", "driver"])
def test_optimized_trajectory_beats_10000_random_ones(domains, random_features, name):
    domain = domains[name]
    for i, weights in enumerate(unit_sphere(3, domain.d, rng=5)):
        result = optimize_trajectory(domain, weights, n_restarts=4, max_evaluations=5_000, rng=i)
        assert result.reward > (random_features[name] @ weights).max()


@pytest.mark.parametrize("method", ["lbfgsb", "cmaes"])
def test_result_is_inside_the_box_and_consistent(domains, method):
    domain = domains["driver"]
    weights = np.array([0.5, -0.5, 0.5, -0.5])
    result = optimize_trajectory(
        domain, weights, n_restarts=2, method=method, max_evaluations=2_000, rng=0
    )
    low, high = domain.bounds
    assert result.params.shape == (domain.n_params,) and result.features.shape == (domain.d,)
    assert np.all(result.params >= low) and np.all(result.params <= high)
    np.testing.assert_allclose(result.features, domain.features(result.params), atol=1e-12)
    assert result.reward == pytest.approx(result.features @ weights)
    assert result.method == method
    assert result.n_evaluations <= 2_000


def test_same_seed_same_trajectory(domains):
    domain = domains["lds"]
    weights = unit_sphere(1, domain.d, rng=1)[0]
    for method in ("lbfgsb", "cmaes"):
        a = optimize_trajectory(domain, weights, n_restarts=2, method=method, rng=7)
        b = optimize_trajectory(domain, weights, n_restarts=2, method=method, rng=7)
        np.testing.assert_array_equal(a.params, b.params)
        assert a.reward == b.reward and a.n_evaluations == b.n_evaluations


def test_the_budget_is_never_exceeded(domains):
    domain = domains["driver"]
    weights = np.array([1.0, -1.0, 0.0, -1.0]) / np.sqrt(3)
    for method in ("lbfgsb", "cmaes"):
        for budget in (1, 57, 400):
            result = optimize_trajectory(
                domain, weights, method=method, max_evaluations=budget, rng=0
            )
            assert 1 <= result.n_evaluations <= budget


def test_no_restart_gives_the_best_of_the_random_batch(domains):
    domain = domains["lds"]
    weights = unit_sphere(1, domain.d, rng=2)[0]
    result = optimize_trajectory(domain, weights, n_restarts=0, n_random=50, rng=3)
    batch = domain.sample_params(50, rng=3)
    rewards = domain.batch_features(batch) @ weights
    np.testing.assert_array_equal(result.params, batch[np.argmax(rewards)])
    assert result.n_evaluations == 50
    refined = optimize_trajectory(domain, weights, n_restarts=2, n_random=50, rng=3)
    assert refined.reward > result.reward


def test_auto_method_follows_the_domain(domains):
    weights = unit_sphere(1, 6, rng=4)[0]
    assert optimize_trajectory(domains["lds"], weights, n_restarts=1, rng=0).method == "lbfgsb"
    rough = optimize_trajectory(
        RoughLDS(), weights, n_restarts=2, max_evaluations=3_000, n_random=200, rng=0
    )
    assert rough.method == "cmaes"
    random_rewards = domains["lds"].batch_features(domains["lds"].sample_params(3_000, rng=9))
    assert rough.reward > (random_rewards @ weights).max()


def test_cmaes_beats_random_search_of_the_same_budget(domains, random_features):
    domain = domains["driver"]
    for i, weights in enumerate(unit_sphere(3, domain.d, rng=11)):
        result = optimize_trajectory(
            domain, weights, method="cmaes", n_restarts=2, max_evaluations=3_000, rng=i
        )
        assert result.n_evaluations <= 3_000
        assert result.reward > (random_features["driver"][:3_000] @ weights).max()


def test_best_in_set_by_hand():
    features = np.array([[1.0, 0.0], [0.0, 1.0], [2.0, 2.0], [-1.0, 5.0], [2.0, -3.0]])
    assert best_in_set(features, [1.0, 0.0]).tolist() == [2]
    # Rewards 1, 0, 2, -1, 2: the tie between 2 and 4 goes to the lower index.
    assert best_in_set(features, [1.0, 0.0], n=3).tolist() == [2, 4, 0]
    assert best_in_set(features, [0.0, 1.0], n=2).tolist() == [3, 2]
    assert best_in_set(features, np.array([1.0, 1.0]), n=5).dtype == np.int64


def test_errors_name_the_argument(domains):
    domain = domains["lds"]
    with pytest.raises(
        InputError, match=r"`weights` must hold one weight per feature, shape \(6,\)"
    ):
        optimize_trajectory(domain, np.ones(4), rng=0)
    with pytest.raises(InputError, match="`weights` must be a 1-D array"):
        optimize_trajectory(domain, np.ones((2, 6)), rng=0)
    with pytest.raises(InputError, match="`method` must be one of"):
        optimize_trajectory(domain, np.ones(6), method="newton", rng=0)
    with pytest.raises(InputError, match="`max_evaluations` must be an integer >= 1"):
        optimize_trajectory(domain, np.ones(6), max_evaluations=0, rng=0)
    with pytest.raises(InputError, match="`n_restarts`"):
        optimize_trajectory(domain, np.ones(6), n_restarts=-1, rng=0)
    with pytest.raises(InputError, match="`fd_step`"):
        optimize_trajectory(domain, np.ones(6), fd_step=0.0, rng=0)
    features = np.zeros((3, 2))
    with pytest.raises(InputError, match="`n` must be at most the 3 trajectories"):
        best_in_set(features, [1.0, 0.0], n=4)
    with pytest.raises(InputError, match=r"shape \(2,\); got shape \(3,\)"):
        best_in_set(features, [1.0, 0.0, 0.0])
    with pytest.raises(InputError, match="`features` must be a 2-D array"):
        best_in_set(np.zeros(3), [1.0])
