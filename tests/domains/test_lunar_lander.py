"""Lunar Lander domain: fixed seed, features against a slow reference, early ends, render."""

import math
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dempref.domains import lunar_lander, make
from dempref.domains.lunar_lander import LunarLander, raw_features
from dempref.errors import InputError


def reference_features(observations):
    """Plain-Python features of the paper's domain, standardized with the recorded constants."""
    n = len(observations)
    pad = angle = velocity = 0.0
    for t, o in enumerate(observations):
        pad += -15 * math.exp(-math.sqrt(o[0] ** 2 + o[1] ** 2))
        angle += 15 * math.exp(-abs(o[4]))
        if t >= int(0.2 * n):
            velocity += -10 * math.exp(-math.sqrt(o[2] ** 2 + o[3] ** 2))
    last = observations[-1]
    final = -30 * math.exp(-math.sqrt(last[0] ** 2 + last[1] ** 2))
    raw = np.array([pad / n, angle / n, velocity / n, final])
    return (raw - lunar_lander.FEATURE_MEAN) / lunar_lander.FEATURE_STD


@pytest.fixture(scope="module")
def domain():
    lander = LunarLander()
    yield lander
    lander.close()


def test_registry_and_sizes(domain):
    made = make("lunar_lander")
    assert isinstance(made, LunarLander)
    made.close()
    assert (domain.d, domain.n_params, domain.horizon, domain.n_chunks) == (4, 20, 150, 10)
    assert domain.name == "lunar_lander"
    assert domain.feature_names == ("pad_distance", "angle", "velocity", "final_distance")
    low, high = domain.bounds
    np.testing.assert_array_equal(low, -np.ones(20))
    np.testing.assert_array_equal(high, np.ones(20))


def test_fixed_seed_gives_identical_rollouts(domain):
    params = domain.sample_params(1, rng=7)[0]
    first, second = domain.rollout(params), domain.rollout(params)
    np.testing.assert_array_equal(first.states, second.states)
    other = LunarLander(seed=0)
    np.testing.assert_array_equal(other.rollout(params).states, first.states)
    other.close()


def test_other_seed_gives_another_push(domain):
    other = LunarLander(seed=1)
    controls = np.zeros((150, 2))
    first_other = other.rollout_controls(controls).states[0]
    assert not np.allclose(first_other, domain.rollout_controls(controls).states[0])
    other.close()


def test_chunks_are_held_fifteen_steps(domain):
    params = np.tile([0.9, 0.0], 10)  # strong main engine, no lateral engines
    params[2:4] = [0.7, 0.2]
    trajectory = domain.rollout(params)
    n = len(trajectory.controls)
    assert n >= 30
    np.testing.assert_array_equal(trajectory.controls[:15], [[0.9, 0.0]] * 15)
    np.testing.assert_array_equal(trajectory.controls[15:30], [[0.7, 0.2]] * 15)


@settings(max_examples=8, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=20, max_size=20))
def test_features_match_slow_reference(domain, params):
    trajectory = domain.rollout(params)
    expected = reference_features(trajectory.states)
    np.testing.assert_allclose(domain.trajectory_features(trajectory), expected, rtol=1e-10)
    np.testing.assert_allclose(domain.batch_features([params])[0], expected, rtol=1e-10)


def test_batch_features_equal_single_features(domain):
    params = domain.sample_params(4, rng=11)
    batch = domain.batch_features(params)
    assert batch.shape == (4, 4)
    for row, features in zip(params, batch, strict=True):
        np.testing.assert_array_equal(domain.features(row), features)


def test_random_features_are_of_order_one(domain):
    # Standardized with constants measured on other random draws: mean ~0, std ~1.
    features = domain.batch_features(domain.sample_params(300, rng=12345))
    assert np.all(np.abs(features.mean(axis=0)) < 0.3)
    assert np.all((features.std(axis=0) > 0.7) & (features.std(axis=0) < 1.4))


def test_early_termination_uses_states_reached(domain):
    # Engines off: the lander falls and crashes long before 150 steps.
    trajectory = domain.rollout(np.zeros(20))
    n_states = len(trajectory.states)
    assert trajectory.extra["terminated"]
    assert 10 < n_states < 151
    assert trajectory.controls.shape == (n_states - 1, 2)
    assert trajectory.extra["rewards"].shape == (n_states - 1,)
    features = domain.trajectory_features(trajectory)
    assert np.all(np.isfinite(features))
    np.testing.assert_allclose(features, reference_features(trajectory.states), rtol=1e-10)


def test_velocity_is_quiet_over_the_first_fifth():
    observations = np.zeros((10, 8))
    observations[:, 0] = 3.0  # far from the pad
    raw = raw_features(observations)
    # 10 states, speed 0: velocity term -10 on the last 8, 0 on the first 2.
    assert raw[2] == pytest.approx(-10 * 8 / 10)
    assert raw[0] == pytest.approx(-15 * math.exp(-3))
    assert raw[1] == pytest.approx(15.0)
    assert raw[3] == pytest.approx(-30 * math.exp(-3))


def test_teleoperated_controls(domain):
    hover = np.tile([0.2, 0.0], (40, 1))  # a short demonstration, one control per step
    trajectory = domain.rollout_controls(hover)
    assert len(trajectory.states) <= 41
    np.testing.assert_array_equal(trajectory.controls, hover[: len(trajectory.controls)])
    with pytest.raises(InputError, match=r"shape \(150, 2\) \(1\.\.150 steps"):
        domain.rollout_controls(np.zeros((151, 2)))
    bad = hover.copy()
    bad[5, 1] = 1.5
    with pytest.raises(InputError, match=r"control bounds.*step 5"):
        domain.rollout_controls(bad)


def test_out_of_bounds_params(domain):
    with pytest.raises(InputError, match=r"within the bounds"):
        domain.features(np.full(20, -1.2))


def test_render_replays_the_trajectory(domain):
    trajectory = domain.rollout(np.zeros(20))
    frames = domain.render(trajectory)
    assert len(frames) == len(trajectory.states)
    assert all(f.dtype == np.uint8 and f.shape == (400, 600, 3) for f in frames)
    assert frames[0].std() > 0
    assert not np.array_equal(frames[0], frames[-1])
    assert len(domain.render(trajectory, stride=10)) == len(range(0, len(frames), 10)) + (
        (len(frames) - 1) % 10 != 0
    )


def test_pickled_copy_gives_the_same_features(domain):
    # Worker processes (joblib) receive pickled domains; the copy makes its own simulator.
    params = domain.sample_params(2, rng=4)
    copy = pickle.loads(pickle.dumps(domain))
    np.testing.assert_array_equal(copy.batch_features(params), domain.batch_features(params))
    copy.close()
