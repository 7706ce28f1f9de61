"""LDS domain: hand-computed dynamics, a slow reference for the features, errors, render."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dempref.domains import lds, make
from dempref.domains.lds import LDS
from dempref.errors import InputError

A = (1.0, 0.5, 1.2)  # position gains of the paper's LDS
B = (1.0, 0.3, 1.5)  # input gains
C_SPEED = (0.3805254, 0.11415762, 0.5707881)
C_DIST = (4.072655, 0.94199475, 7.10111927)
LOW = (-0.1, -0.2, -0.1)
HIGH = (0.1, 0.2, 0.1)


def reference_features(params):
    """Plain-Python rollout and features of one parameter vector (15 values)."""
    p, v = [0.0] * 3, [0.0] * 3
    sum_speed, sum_dist = [0.0] * 3, [0.0] * 3
    for t in range(25):
        chunk = t // 5
        for k in range(3):
            p[k] = p[k] + A[k] * v[k]
            v[k] = v[k] + B[k] * params[3 * chunk + k]
            sum_speed[k] += abs(v[k])
            sum_dist[k] += abs(p[k] - 1.0)
    out = []
    for k in range(3):
        out.append(3 * (sum_speed[k] / 25) / C_SPEED[k])
        out.append(3 * (sum_dist[k] / 25) / C_DIST[k])
    return out


def params_strategy(n_max):
    value = st.floats(0.0, 1.0, allow_nan=False)
    row = st.lists(value, min_size=15, max_size=15).map(
        lambda u: [LOW[i % 3] + x * (HIGH[i % 3] - LOW[i % 3]) for i, x in enumerate(u)]
    )
    return st.lists(row, min_size=1, max_size=n_max)


def test_registry_and_sizes():
    domain = make("lds")
    assert isinstance(domain, LDS)
    assert (domain.d, domain.n_params, domain.horizon, domain.n_chunks) == (6, 15, 25, 5)
    low, high = domain.bounds
    np.testing.assert_array_equal(low, np.tile(LOW, 5))
    np.testing.assert_array_equal(high, np.tile(HIGH, 5))


def test_constant_input_matches_closed_form():
    # With u constant: v_t = t b u and p_t = a b u t (t - 1) / 2.
    u = np.array([0.1, 0.2, -0.1])
    trajectory = LDS().rollout(np.tile(u, 5))
    t = np.arange(26)[:, None]
    velocity = t * np.array(B) * u
    position = np.array(A) * np.array(B) * u * t * (t - 1) / 2
    np.testing.assert_allclose(trajectory.states[:, 1::2], velocity, atol=1e-12)
    np.testing.assert_allclose(trajectory.states[:, 0::2], position, atol=1e-12)
    # First two steps by hand: position moves with the old velocity.
    np.testing.assert_allclose(trajectory.states[1], [0, 0.1, 0, 0.06, 0, -0.15], atol=1e-12)
    np.testing.assert_allclose(
        trajectory.states[2], [0.1, 0.2, 0.03, 0.12, -0.18, -0.3], atol=1e-12
    )


def test_chunks_are_held_five_steps():
    params = np.linspace(-0.1, 0.1, 15) * np.tile([1.0, 2.0, 1.0], 5)
    trajectory = LDS().rollout(params)
    assert trajectory.controls.shape == (25, 3)
    for chunk in range(5):
        expected = params[3 * chunk : 3 * chunk + 3]
        np.testing.assert_array_equal(
            trajectory.controls[5 * chunk : 5 * chunk + 5], [expected] * 5
        )


@settings(max_examples=30, deadline=None)
@given(params_strategy(6))
def test_batch_features_match_slow_reference(rows):
    domain = LDS()
    batch = domain.batch_features(np.array(rows))
    expected = np.array([reference_features(row) for row in rows])
    np.testing.assert_allclose(batch, expected, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(domain.features(rows[0]), expected[0], rtol=1e-10, atol=1e-12)


def test_batch_blocks_give_the_same_features(monkeypatch):
    domain = LDS()
    params = domain.sample_params(23, rng=1)
    whole = domain.batch_features(params)
    monkeypatch.setattr(lds, "_BLOCK", 5)
    np.testing.assert_array_equal(domain.batch_features(params), whole)


def test_zero_input_features():
    # Nothing moves: speeds 0, and |p - 1| = 1 at every step.
    features = LDS().features(np.zeros(15))
    np.testing.assert_allclose(features[0::2], 0.0)
    np.testing.assert_allclose(features[1::2], 3.0 / np.array(C_DIST))


def test_deterministic():
    domain = LDS()
    params = domain.sample_params(4, rng=3)
    np.testing.assert_array_equal(domain.batch_features(params), domain.batch_features(params))


def test_out_of_bounds_params_are_rejected():
    params = np.zeros(15)
    params[1] = 0.25  # u2 bound is 0.2
    with pytest.raises(InputError, match=r"within the bounds"):
        LDS().batch_features(params)


def test_wrong_number_of_params_is_rejected():
    with pytest.raises(InputError, match=r"must have 15 values per trajectory.*got 14"):
        LDS().features(np.zeros(14))


def test_bad_controls_are_rejected():
    domain = LDS()
    with pytest.raises(InputError, match=r"shape \(25, 3\).*got shape \(24, 3\)"):
        domain.rollout_controls(np.zeros((24, 3)))
    controls = np.zeros((25, 3))
    controls[7, 2] = 0.5
    with pytest.raises(InputError, match=r"control bounds.*step 7"):
        domain.rollout_controls(controls)
    with pytest.raises(InputError, match=r"NaN"):
        domain.rollout_controls(np.full((25, 3), np.nan))
    with pytest.raises(InputError, match=r"no initial-state parameters"):
        domain.rollout_controls(np.zeros((25, 3)), initial=np.zeros(2))


def test_render_frames():
    domain = LDS()
    trajectory = domain.rollout(domain.sample_params(1, rng=0)[0])
    frames = domain.render(trajectory)
    assert len(frames) == 26
    assert all(f.dtype == np.uint8 and f.ndim == 3 and f.shape[2] == 3 for f in frames)
    assert len({f.shape for f in frames}) == 1
    assert frames[0].size > 0 and frames[-1].std() > 0
    # The curves are revealed over time, and the last frame is the finished plot.
    assert not np.array_equal(frames[1], frames[-1])
    (still,) = domain.render(trajectory, animate=False)
    np.testing.assert_array_equal(still, frames[-1])
