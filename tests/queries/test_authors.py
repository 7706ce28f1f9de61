"""The authors' demonstrations and query sources, and the priors they give."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dempref.cli import main
from dempref.core.belief import Belief, SamplerSettings
from dempref.core.choice import Strict
from dempref.core.metrics import alignment
from dempref.domains import make
from dempref.domains.trajopt import authors_demonstrations, restarted_lbfgsb
from dempref.errors import InputError
from dempref.queries.authors import (
    AuthorsDriverQueries,
    RandomFreshQueries,
    authors_queries,
    driver_query_objective,
    driver_query_params,
    hinge_volume_removal,
    optimize_driver_query,
)
from dempref.util.seeding import unit_ball

DRIVER_WEIGHTS = np.array([0.5, -0.2, 0.2, -0.7])
FETCH_WEIGHTS = np.array([-0.9, -0.3, 0.6])


@pytest.fixture(scope="module")
def driver_demo():
    """The authors' Driver demonstration under their true weights (one planner run)."""
    return make("driver", features="paper").authors_demonstration(DRIVER_WEIGHTS)


# ----- demonstrations ---------------------------------------------------------------------------
def test_driver_gives_identical_copies_and_fetch_its_one_recorded_demonstration(driver_demo):
    driver = make("driver", features="paper")
    calls = []

    def counted(i, rng):
        calls.append(i)
        return driver_demo

    three = authors_demonstrations(driver, DRIVER_WEIGHTS, 3, demonstrate=counted)
    assert calls == [0]  # deterministic: planned once
    assert three.features.shape == (3, 4) and np.all(three.features == driver_demo.features)
    assert len(three.trajectories) == 3 and "identical copies" in three.note

    fetch = make("fetch", features="paper", n_threads=1)
    for n in (1, 3):
        demos = authors_demonstrations(fetch, FETCH_WEIGHTS, n)
        np.testing.assert_array_equal(demos.features, [[-4.944, -1.041, 32.370]])
        assert demos.trajectories == () and "not available" in demos.note
    assert authors_demonstrations(fetch, FETCH_WEIGHTS, 0).features.shape == (0, 3)
    fetch.close()


def test_fetch_can_show_a_trajectory_made_as_the_authors_generator_made_theirs():
    fetch = make("fetch", features="paper", n_threads=1)
    demo = fetch.generated_demonstration(n_restarts=1, maxfun=30, rng=0)
    np.testing.assert_allclose(fetch.trajectory_features(demo.trajectory), demo.features)
    start = fetch.sample_params(1, rng=0)[0]  # the restart's start
    w = np.array([-0.3, -0.3, 0.9]) / np.linalg.norm([-0.3, -0.3, 0.9])
    assert demo.features @ w >= fetch.features(start) @ w
    fetch.close()


def test_domains_without_the_authors_procedure_say_so():
    with pytest.raises(InputError, match="no demonstration procedure of the authors' code"):
        authors_demonstrations(make("driver"), DRIVER_WEIGHTS, 1)
    with pytest.raises(InputError, match=r"shape \(4,\)"):
        authors_demonstrations(make("driver", features="paper"), [1.0, 2.0], 1)


def test_lander_demonstrations_differ_and_the_first_of_three_is_the_one_of_one():
    from dempref.domains import AuthorsDemo

    env = make("lunar_lander", features="paper")
    weights = [-0.4, 0.4, -0.2, -0.7]

    def drawn(i, rng):  # stands in for the search: what matters is which generator it gets
        return AuthorsDemo(rng.normal(size=4))

    one = authors_demonstrations(env, weights, 1, rng=5, demonstrate=drawn)
    three = authors_demonstrations(env, weights, 3, rng=5, demonstrate=drawn)
    np.testing.assert_array_equal(three.features[0], one.features[0])
    assert len({tuple(row) for row in three.features}) == 3
    assert "differ" in three.note

    demo = env.authors_demonstration(weights, rng=np.random.default_rng(2), n_restarts=1)
    np.testing.assert_allclose(env.trajectory_features(demo.trajectory), demo.features)
    start = env.sample_params(1, rng=np.random.default_rng(2))[0]  # the restart's start
    w = np.asarray(weights) / np.linalg.norm(weights)
    assert demo.features @ w >= env.features(start) @ w
    env.close()


def test_restarted_search_keeps_its_best_restart_and_repeats_by_seed():
    env = make("lds", features="paper")
    w = np.array([-1.0, -1.0, -1.0, -1.0, -1.0, -1.0])
    first = restarted_lbfgsb(env, w, n_restarts=3, maxfun=100, rng=1)
    again = restarted_lbfgsb(env, w, n_restarts=3, maxfun=100, rng=1)
    np.testing.assert_array_equal(first.params, again.params)
    starts = env.sample_params(3, rng=1)  # the same draws as the restarts' starts
    assert first.reward >= np.max(env.batch_features(starts) @ w) - 1e-12
    np.testing.assert_allclose(first.features, env.features(first.params))
    assert first.n_evaluations > 3
    with pytest.raises(InputError, match="not all 0"):
        restarted_lbfgsb(env, np.zeros(6), n_restarts=1)


def test_remembering_rollouts_by_their_float32_actions_changes_nothing():
    env = make("lunar_lander", features="paper")
    w = [-0.4, 0.4, -0.2, -0.7]
    every = restarted_lbfgsb(env, w, n_restarts=1, rng=2)
    remembered = restarted_lbfgsb(env, w, n_restarts=1, rng=2, same_if_cast_to=np.float32)
    np.testing.assert_array_equal(remembered.params, every.params)
    np.testing.assert_array_equal(remembered.features, every.features)
    assert remembered.n_evaluations < every.n_evaluations
    env.close()


def test_demonstration_source_authors_caches_and_checks_its_domain(tmp_path, monkeypatch):
    from dempref import runs
    from dempref.domains.paper_driver import PaperDriver
    from dempref.learner_spec import LearnerSpec
    from dempref.queries.sets import QuerySet

    seeds = runs.SeedTree.of_run(0)
    person = runs.simulated_user(LearnerSpec(), 4, seeds, weights=DRIVER_WEIGHTS)
    query_set = QuerySet.from_features(np.eye(4))
    kwargs = {"query_set": query_set, "seed": seeds.demonstrations, "cache_dir": tmp_path}
    first = runs.demonstrations(person, 2, source="authors", domain="driver@paper", **kwargs)
    assert first.shape == (2, 4) and np.all(first[0] == first[1])

    def refuse(*args, **kwargs):
        raise AssertionError("the cached demonstration was computed again")

    monkeypatch.setattr(PaperDriver, "authors_demonstration", refuse)
    again = runs.demonstrations(person, 2, source="authors", domain="driver@paper", **kwargs)
    np.testing.assert_array_equal(again, first)
    with pytest.raises(InputError, match="--domain-features paper"):
        runs.demonstrations(person, 1, source="authors", domain="driver", **kwargs)


# ----- the prior of the demonstrations experiment ------------------------------------------------
def brute_force_prior_alignment(demos, true_weights, beta_demo, n=1_000_000, seed=0):
    """Self-normalized importance sampling of the uniform unit ball: the mean cosine with
    the true weights under the prior tilted by exp(beta_D w . sum of demos)."""
    rng = np.random.default_rng(seed)
    d = len(true_weights)
    directions = rng.normal(size=(n, d))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    w = directions * rng.random(n)[:, None] ** (1 / d)
    log_weight = beta_demo * w @ np.sum(demos, axis=0)
    weight = np.exp(log_weight - log_weight.max())
    cosines = directions @ (true_weights / np.linalg.norm(true_weights))
    return float(np.sum(weight * cosines) / np.sum(weight))


@pytest.mark.parametrize(("n_demos", "authors"), [(1, 0.741), (3, 0.856)])
def test_driver_prior_from_the_paper_demonstration_term_reaches_the_authors(
    driver_demo, n_demos, authors
):
    demos = np.tile(driver_demo.features, (n_demos, 1))
    belief = Belief(4, Strict(beta=5.0), beta_demo=0.1, demo_likelihood="paper")
    belief = belief.with_demonstrations(demos)
    settings = SamplerSettings(n_samples=3000, n_chains=100, burn_in=1000, thin=10)
    sampled = alignment(DRIVER_WEIGHTS, belief.sample(settings, rng=0))
    brute = brute_force_prior_alignment(demos, DRIVER_WEIGHTS, 0.1)
    assert abs(sampled - authors) < 0.05
    assert abs(brute - authors) < 0.02
    assert abs(sampled - brute) < 0.03
    # beta_D = 0.02 (the paper's text) does not reach it: the test can tell them apart.
    assert abs(brute_force_prior_alignment(demos, DRIVER_WEIGHTS, 0.02) - authors) > 0.15


def test_fetch_prior_from_its_recorded_demonstration_reaches_the_authors():
    demos = np.array([[-4.944, -1.041, 32.370]])
    assert abs(brute_force_prior_alignment(demos, FETCH_WEIGHTS, 0.1) - 0.408) < 0.02


# ----- query sources ---------------------------------------------------------------------------
def hand_hinge_volume_removal(delta, weights, beta=5.0):
    first = second = 0.0
    for w in weights:
        a = float(w @ delta)
        first += (1 - min(1.0, np.exp(beta * a))) / len(weights)
        second += (1 - min(1.0, np.exp(-beta * a))) / len(weights)
    return min(first, second)


@given(
    arrays(np.float64, 4, elements=st.floats(-3, 3)),
    st.integers(1, 40),
    st.integers(0, 10_000),
)
def test_hinge_volume_removal_matches_a_loop(delta, n, seed):
    weights = unit_ball(n, 4, rng=seed)
    value, _ = hinge_volume_removal(delta, weights)
    assert value == pytest.approx(hand_hinge_volume_removal(delta, weights), abs=1e-12)
    assert 0.0 <= value <= 0.5


@given(arrays(np.float64, 4, elements=st.floats(-3, 3)), st.integers(0, 10_000))
def test_the_authors_mean_inside_objective_is_zero_for_every_query(delta, seed):
    """Why their Lander and Fetch queries were random: with the samples' mean inside the
    exponential, one of the two terms is always 0."""
    m = float(np.mean(unit_ball(30, 4, rng=seed) @ delta))
    assert min(1 - min(1.0, np.exp(5 * m)), 1 - min(1.0, np.exp(-5 * m))) == 0.0


def test_driver_query_objective_and_its_gradient_are_exact():
    from scipy.optimize import approx_fprime

    env = make("driver", features="paper")
    weights = unit_ball(150, 4, rng=3)
    rng = np.random.default_rng(4)
    low, high = env.bounds
    z_low = np.concatenate([low[:28], np.tile(low[28:], 2)])
    z_high = np.concatenate([high[:28], np.tile(high[28:], 2)])
    for _ in range(3):
        z = rng.uniform(z_low, z_high)
        value, gradient = driver_query_objective(z, env, weights)
        options = driver_query_params(z, env)
        np.testing.assert_array_equal(options[0, :28], options[1, :28])  # shared scenario
        features = env.batch_features(options)
        assert value == pytest.approx(hand_hinge_volume_removal(features[0] - features[1], weights))
        numeric = approx_fprime(z, lambda x: driver_query_objective(x, env, weights)[0], 1e-7)
        np.testing.assert_allclose(gradient, numeric, atol=1e-4 * max(1, np.abs(gradient).max()))
        assert np.all(gradient[46:48] == 0) and np.all(gradient[66:68] == 0)  # last controls


def test_driver_query_optimization_improves_on_its_random_start():
    env = make("driver", features="paper")
    weights = unit_ball(100, 4, rng=0)
    query = optimize_driver_query(env, weights, rng=7)
    low, high = env.bounds
    start = np.random.default_rng(7).uniform(
        np.concatenate([low[:28], np.tile(low[28:], 2)]),
        np.concatenate([high[:28], np.tile(high[28:], 2)]),
    )
    assert query.value >= driver_query_objective(start, env, weights)[0]
    np.testing.assert_allclose(query.features, env.batch_features(query.params))
    assert query.params.shape == (2, 48)


def test_authors_query_sources_run_in_the_learner():
    from dempref.learner import Learner
    from dempref.learner_spec import LearnerSpec

    driver = make("driver", features="paper")
    source = authors_queries(driver)
    assert isinstance(source, AuthorsDriverQueries)
    learner = Learner.from_spec(LearnerSpec(choice="strict", beta=5.0), source, rng=0)
    user = lambda features: int(np.argmax(features @ DRIVER_WEIGHTS))  # noqa: E731
    history = learner.run(user, max_queries=2, true_weights=DRIVER_WEIGHTS)
    assert len(history.records) == 2 and source.n_queries == 2
    assert all(0 <= r.objective <= 0.5 for r in history.records)

    lds = make("lds", features="paper")
    with pytest.raises(InputError, match="no query source of the authors'"):
        authors_queries(lds)


def test_random_fresh_queries_are_uniform_draws_of_value_zero():
    from dempref.core.acquisition import get_acquisition
    from dempref.core.belief import BeliefSamples
    from dempref.core.objective import Objective

    env = make("lunar_lander", features="paper")
    source = authors_queries(env)
    assert isinstance(source, RandomFreshQueries)
    samples = BeliefSamples(weights=unit_ball(10, 4, rng=0))
    objective = Objective(samples, Strict(), get_acquisition("information"))
    selection = source.select(objective, rng=3)
    assert selection.value == 0.0
    np.testing.assert_array_equal(source.params(0), env.sample_params(2, rng=3))
    np.testing.assert_allclose(source.query(0), env.batch_features(source.params(0)))
    env.close()


# ----- the command line -------------------------------------------------------------------------
def test_simulate_prints_the_authors_prior_and_what_the_demonstrations_are(
    tmp_path, capsys, monkeypatch
):
    monkeypatch.setenv("DEMPREF_CACHE", str(tmp_path / "cache"))
    common = [
        "simulate",
        "--domain",
        "driver",
        "--domain-features",
        "paper",
        "--demo-source",
        "authors",
        "--demo-likelihood",
        "paper",
        "--beta-demo",
        "0.1",
        "--max-queries",
        "0",
        "--true-weights",
        "0.5,-0.2,0.2,-0.7",
        "--query-set-size",
        "2000",
        "--samples",
        "1000",
        "--quiet",
    ]
    found = {}
    for n_demos in (1, 3):
        assert main([*common, "--demos", str(n_demos)]) == 0
        out = capsys.readouterr().out
        assert "identical copies" in out
        line = next(x for x in out.splitlines() if x.startswith("alignment:"))
        found[n_demos] = float(line.split()[1])
    assert abs(found[1] - 0.741) < 0.05 and abs(found[3] - 0.856) < 0.05
    assert (tmp_path / "cache" / "query-sets" / "driver@paper-n2000-seed0.npz").is_file()


def test_commands_refuse_feature_maps_a_domain_does_not_have(tmp_path, capsys):
    args = ["simulate", "--domain", "tosser", "--domain-features", "paper", "--quiet"]
    assert main(args) == 2
    assert "'tosser' has no 'paper' feature map" in capsys.readouterr().err
    args = ["simulate", "--domain", "driver", "--demo-source", "authors", "--demos", "1"]
    assert main([*args, "--query-set-size", "50", "--quiet"]) == 2
    assert "--domain-features paper" in capsys.readouterr().err
    out = str(tmp_path / "x.npz")
    assert (
        main(
            [
                "sample-queries",
                "--domain",
                "lds",
                "--domain-features",
                "nope",
                "-n",
                "5",
                "--out",
                out,
            ]
        )
        == 2
    )


def test_sample_queries_and_render_take_the_feature_map(tmp_path, capsys):
    out = tmp_path / "lds.npz"
    args = ["sample-queries", "--domain", "lds", "--domain-features", "paper", "-n", "20"]
    assert main([*args, "--out", str(out), "--jobs", "1", "--quiet"]) == 0
    from dempref.queries.sets import QuerySet

    saved = QuerySet.load(out)
    assert saved.metadata["domain"] == "lds@paper" and saved.params.shape == (20, 2, 15)
    picture = tmp_path / "driver.png"
    args = ["render", "--domain", "driver", "--domain-features", "paper", "--random", "1"]
    assert main([*args, "--out", str(picture)]) == 0
    assert picture.is_file() and "features: lane=" in capsys.readouterr().out


def test_experiment_settings_carry_the_feature_map():
    from dempref.experiments.spec import Settings

    assert Settings(domain_features="paper").domain_key("driver") == "driver@paper"
    assert Settings().domain_key("driver") == "driver"
    with pytest.raises(InputError, match="domain_features"):
        Settings(domain_features="theirs")
    with pytest.raises(InputError, match="no 'paper' feature map"):
        Settings(domain_features="paper").domain_key("tosser")
