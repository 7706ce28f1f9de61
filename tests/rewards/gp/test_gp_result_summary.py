"""The result page's reading of a learned reward (dempref.learned), the learner's
posterior-mean reward and answer probabilities, and trajectory optimization under any
reward of the features."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dempref.domains import make
from dempref.domains.trajopt import optimize_trajectory
from dempref.errors import InputError
from dempref.learned import SURE, phrase, shape, summarize, top_two
from dempref.learner import Learner
from dempref.learner_spec import LearnerSpec
from dempref.queries.sets import QuerySet
from dempref.users import RewardUser

GRID = np.linspace(-1.0, 1.0, 25)


@pytest.mark.parametrize(
    ("curve", "kind", "where"),
    [
        (-((GRID - 0.3) ** 2), "peak", 0.3),
        ((GRID + 0.2) ** 2, "dip", -0.2),
        ((GRID + 0.5) ** 2, "increasing", None),  # its left end only a little above the dip
        (GRID**3, "increasing", None),
        (-2 * GRID, "decreasing", None),
        (-((GRID - 0.95) ** 2), "increasing", None),  # its top at the range's end
    ],
)
def test_the_shape_of_a_curve(curve, kind, where):
    found, at = shape(GRID, curve, float(np.ptp(curve)))
    assert found == kind
    if where is None:
        assert at is None
    else:
        assert at == pytest.approx(where, abs=GRID[1] - GRID[0])


def test_phrases_say_perhaps_when_the_samples_disagree():
    assert phrase("speed", "increasing", None, 0.9) == "better when it scores higher on speed"
    perhaps = "perhaps better when it scores higher on speed"
    assert phrase("speed", "increasing", None, SURE - 0.01) == perhaps
    assert phrase("dist_2", "peak", 0.4123, 1.0) == "best near dist 2 = 0.412"
    assert phrase("dist_2", "dip", 0.4, rank=0.3) == (
        "worst at a dist 2 above 30 % of the robot's random tries"
    )
    assert phrase("lane", "flat", None) == "lane matters little"


def test_phrases_speak_the_domains_words_and_units():
    from dempref.domains.driver import LANE_SCALE, LANE_WIDTH, Driver

    lane = Driver.feature_words("lane")
    assert phrase(lane, "increasing", None) == "better when it keeps closer to the lane centre"
    assert phrase(lane, "decreasing", None) == "better when it strays further from the lane centre"
    # A lane feature of exp(-30 d^2) / LANE_SCALE for a car held d = 0.3 lane widths off.
    at = np.exp(-30 * (0.3 * LANE_WIDTH) ** 2) / LANE_SCALE
    assert phrase(lane, "peak", at) == (
        "best when the distance from a lane centre is about 0.3 lane widths"
    )


def bowl_learner(n_queries=40):
    """A GP learner taught by a person who wants feature 0 near 0.5, feature 1 high and
    does not care about feature 2."""
    features = np.random.default_rng(0).uniform(-1.5, 1.5, size=(400, 3))

    def truth(phi):
        return -3.0 * (phi[:, 0] - 0.5) ** 2 + 1.5 * phi[:, 1]

    spec = LearnerSpec(reward="gp", gp_features=100, choice="weak", beta=8.0, delta=0.5)
    learner = Learner.from_spec(
        spec,
        QuerySet.from_features(features),
        rng=0,
        demonstrations=features[[np.argmax(truth(features))]],
    )
    learner.run(RewardUser(truth, learner.choice, rng=1), max_queries=n_queries)
    return learner


def test_the_summary_reads_a_bowl_and_a_slope_from_a_taught_gp_reward():
    learner = bowl_learner()
    summary = summarize(
        learner.reward_samples,
        learner.query_set.trajectory_features,
        ["target", "slope", "ignored"],
    )
    target, slope, ignored = summary
    assert target["shape"] == "peak" and target["optimum"] == pytest.approx(0.5, abs=0.35)
    assert slope["shape"] == "increasing" and slope["certainty"] > 0.9
    assert ignored["effect"] < 0.5 * min(target["effect"], slope["effect"])
    for s in summary:
        assert np.all(np.asarray(s["lower"]) <= np.asarray(s["mean"]) + 1e-12)
        assert np.all(np.asarray(s["mean"]) <= np.asarray(s["upper"]) + 1e-12)
        assert s["effect"] == pytest.approx(np.ptp(s["mean"]))
        # The interval is over the samples' own rise between the mean curve's extremes.
        assert s["effect_interval"][0] <= s["effect"] <= s["effect_interval"][1]
    assert top_two(summary) in ((0, 1), (1, 0))


def test_mean_reward_is_the_mean_of_the_samples_rewards_in_any_chunks():
    learner = bowl_learner(n_queries=3)
    phi = np.random.default_rng(3).normal(size=(57, 3))
    expected = learner.reward_samples(phi).mean(axis=0)
    for chunk in (1, 10, 57, 1000):
        np.testing.assert_allclose(learner.mean_reward(phi, chunk=chunk), expected, atol=1e-10)
    assert learner.mean_reward(np.zeros((0, 3))).shape == (0,)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), beta=st.floats(0.1, 50.0))
def test_answer_probabilities_are_the_posterior_predictive(seed, beta):
    rng = np.random.default_rng(seed)
    query_set = QuerySet.from_features(rng.normal(size=(30, 2)))
    learner = Learner.from_spec(LearnerSpec(choice="strict", beta=beta), query_set, rng=seed)
    index = int(rng.integers(len(query_set)))
    a, b = query_set.query(index) @ learner.samples.weights.T  # (M,) each
    # Brute force: the strict model's two probabilities, sample by sample, then averaged.
    p_a = np.mean(1.0 / (1.0 + np.exp(-beta * (a - b))))
    np.testing.assert_allclose(learner.answer_probabilities(index), [p_a, 1 - p_a], rtol=1e-9)


def test_optimizing_a_reward_function_is_optimizing_its_weights():
    domain = make("lds")
    w = np.array([0.5, -0.3, 0.2, 0.6, -0.4, 0.3])
    by_weights = optimize_trajectory(domain, w, n_restarts=1, max_evaluations=500, rng=0)
    by_function = optimize_trajectory(
        domain, reward=lambda f: f @ w, n_restarts=1, max_evaluations=500, rng=0
    )
    np.testing.assert_array_equal(by_weights.params, by_function.params)
    assert by_function.reward == pytest.approx(by_weights.reward)
    # A nonlinear reward: the search finds a trajectory at least as good as a random batch's.
    target = domain.batch_features(domain.sample_params(1, rng=5))[0]

    def bowl(f):
        return -np.sum((f - target) ** 2, axis=1)

    found = optimize_trajectory(domain, reward=bowl, n_restarts=1, max_evaluations=500, rng=0)
    batch = domain.batch_features(domain.sample_params(200, rng=6))
    assert found.reward >= bowl(batch).max()
    assert found.reward == pytest.approx(bowl(found.features[None])[0])


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({}, "got neither"),
        ({"weights": np.ones(6), "reward": np.sum}, "got both"),
        ({"reward": 3.0}, "must be a function"),
        ({"reward": lambda f: f[:, :2]}, "one finite reward per trajectory"),
        ({"reward": lambda f: np.full(len(f), np.nan)}, "one finite reward per trajectory"),
    ],
)
def test_a_bad_reward_is_refused_by_name(arguments, message):
    with pytest.raises(InputError, match=message):
        optimize_trajectory(make("lds"), **arguments, n_restarts=0, max_evaluations=20, rng=0)
