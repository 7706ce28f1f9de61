"""Driver domain: hand-computed motion, a slow reference for the features, errors, render."""

import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dempref.domains import driver, make
from dempref.domains.driver import Driver
from dempref.errors import InputError

DT = 0.1
SCALES = (0.15343634, 0.42202643, 0.06112367, 0.15258019)


def reference_step(state, steer, acc):
    x, y, theta, v = state
    return (
        x + DT * v * math.cos(theta),
        y + DT * v * math.sin(theta),
        theta + DT * v * steer,
        v + DT * (acc - v),
    )


def reference_other_car():
    state = (0.17, 0.0, math.pi / 2, 0.41)
    states = [state]
    for t in range(50):
        if t < 10:
            control = (0.0, 0.41)
        elif t < 20:
            control = (1.0, 0.41)
        elif t < 30:
            control = (-1.0, 0.41)
        else:
            control = (0.0, 1.3 * 0.41)
        state = reference_step(state, *control)
        states.append(state)
    return states


def reference_features(params):
    """Plain-Python rollout and features of one parameter vector (10 values)."""
    other = reference_other_car()
    robot = (0.0, -0.3, math.pi / 2, 0.4)
    sums = [0.0] * 4
    for t in range(50):
        chunk = t // 10
        robot = reference_step(robot, params[2 * chunk], params[2 * chunk + 1])
        x, y, theta, v = robot
        xh, yh = other[t + 1][0], other[t + 1][1]
        sums[0] += math.exp(-30 * min((x - 0.17) ** 2, x**2, (x + 0.17) ** 2))
        sums[1] += (v - 1) ** 2
        sums[2] += math.sin(theta)
        sums[3] += math.exp(-(7 * (x - xh) ** 2 + 3 * (y - yh) ** 2))
    return [s / 50 / c for s, c in zip(sums, SCALES, strict=True)]


@pytest.fixture(scope="module")
def domain():
    return Driver()


def test_registry_and_sizes(domain):
    assert isinstance(make("driver"), Driver)
    assert (domain.d, domain.n_params, domain.horizon, domain.n_chunks) == (4, 10, 50, 5)
    assert domain.dt == pytest.approx(0.1)
    low, high = domain.bounds
    np.testing.assert_array_equal(low, -np.ones(10))
    np.testing.assert_array_equal(high, np.ones(10))


def test_straight_line_with_constant_acceleration(domain):
    # steer 0 keeps θ = π/2 and x = 0; v_t = a + (v_0 - a)(1 - dt)^t; y sums dt v.
    acc = 0.8
    trajectory = domain.rollout(np.tile([0.0, acc], 5))
    t = np.arange(51)
    v = acc + (0.4 - acc) * (1 - DT) ** t
    y = -0.3 + DT * np.concatenate([[0.0], np.cumsum(v[:-1])])
    np.testing.assert_allclose(trajectory.states[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(trajectory.states[:, 2], np.pi / 2, atol=1e-12)
    np.testing.assert_allclose(trajectory.states[:, 3], v, atol=1e-12)
    np.testing.assert_allclose(trajectory.states[:, 1], y, atol=1e-12)
    np.testing.assert_allclose(trajectory.states[1], [0.0, -0.26, np.pi / 2, 0.44], atol=1e-12)


def test_steering_turns_left(domain):
    # steer +1 turns counter-clockwise: heading grows and the car drifts to -x.
    trajectory = domain.rollout(np.tile([1.0, 0.0], 5))
    assert np.all(np.diff(trajectory.states[:, 2]) >= 0)
    assert trajectory.states[-1, 0] < 0


def test_other_car_plan(domain):
    trajectory = domain.rollout(np.zeros(10))
    other = trajectory.extra["other_states"]
    assert other.shape == (51, 4)
    np.testing.assert_allclose(other, reference_other_car(), atol=1e-12)
    np.testing.assert_allclose(other[:11, 0], 0.17)  # straight for 10 steps
    assert abs(other[-1, 0]) < 0.17 / 2  # merged into the robot's (middle) lane
    assert other[-1, 3] > 0.41  # and sped up


def test_chunks_are_held_ten_steps(domain):
    params = np.linspace(-1, 1, 10)
    controls = domain.rollout(params).controls
    assert controls.shape == (50, 2)
    for chunk in range(5):
        np.testing.assert_array_equal(
            controls[10 * chunk : 10 * chunk + 10], [params[2 * chunk : 2 * chunk + 2]] * 10
        )


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=10, max_size=10),
        min_size=1,
        max_size=5,
    )
)
def test_batch_features_match_slow_reference(domain, rows):
    batch = domain.batch_features(np.array(rows))
    expected = np.array([reference_features(row) for row in rows])
    np.testing.assert_allclose(batch, expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(domain.features(rows[-1]), expected[-1], rtol=1e-9, atol=1e-12)


def test_batch_blocks_give_the_same_features(domain, monkeypatch):
    params = domain.sample_params(17, rng=2)
    whole = domain.batch_features(params)
    monkeypatch.setattr(driver, "_BLOCK", 4)
    np.testing.assert_allclose(domain.batch_features(params), whole, rtol=0, atol=1e-15)


def test_random_features_have_unit_spread(domain):
    # The authors' constants are the standard deviations under random parameters.
    features = domain.batch_features(domain.sample_params(20_000, rng=0))
    np.testing.assert_allclose(features.std(axis=0), 1.0, atol=0.03)


def test_deterministic(domain):
    params = domain.sample_params(3, rng=5)
    np.testing.assert_array_equal(domain.batch_features(params), domain.batch_features(params))


def test_errors(domain):
    with pytest.raises(InputError, match=r"within the bounds"):
        domain.features(np.full(10, 1.5))
    with pytest.raises(InputError, match=r"10 values per trajectory"):
        domain.batch_features(np.zeros((2, 8)))
    with pytest.raises(InputError, match=r"shape \(50, 2\)"):
        domain.rollout_controls(np.zeros((50, 3)))
    with pytest.raises(InputError, match=r"step 3"):
        controls = np.zeros((50, 2))
        controls[3] = [0.0, -2.0]
        domain.rollout_controls(controls)


def test_render_frames(domain):
    trajectory = domain.rollout(domain.sample_params(1, rng=0)[0])
    start = time.perf_counter()
    frames = domain.render(trajectory)
    elapsed = time.perf_counter() - start
    assert elapsed < 2.0
    assert len(frames) == 51
    assert all(f.dtype == np.uint8 and f.shape == (500, 400, 3) for f in frames)
    assert frames[0].std() > 0


def test_render_camera_follows_robot(domain):
    # Full throttle ahead: the robot moves far along the road, yet its red body
    # stays at the same place in the image.
    frames = domain.render(domain.rollout(np.tile([0.0, 1.0], 5)))

    def red_centroid(frame):
        red = (frame[..., 0] > 180) & (frame[..., 1] < 80) & (frame[..., 2] < 80)
        rows, cols = np.nonzero(red)
        assert len(rows) > 100
        return rows.mean(), cols.mean()

    np.testing.assert_allclose(red_centroid(frames[0]), red_centroid(frames[-1]), atol=2)


@settings(max_examples=100, deadline=None)
@given(x=st.floats(-5.0, 5.0), half_view=st.floats(0.2, 1.5))
def test_the_camera_keeps_the_road_and_the_robot_in_view(x, half_view):
    from dempref.domains.driver import CAMERA_MARGIN, FENCE_X, camera

    centre, zoom = camera(x, half_view)
    assert 0 < zoom <= 1
    half = half_view / zoom  # road units from the centre to an edge of the zoomed view
    for seen in (-FENCE_X - CAMERA_MARGIN, FENCE_X + CAMERA_MARGIN, x - CAMERA_MARGIN):
        assert centre - half - 1e-9 <= seen <= centre + half + 1e-9
    assert centre - half - 1e-9 <= x + CAMERA_MARGIN <= centre + half + 1e-9
    if abs(x) <= 0.5 * half_view and 2 * half_view >= 2 * (FENCE_X + CAMERA_MARGIN):
        assert (centre, zoom) == (0.0, 1.0)  # near the middle the road stays centred


def test_a_car_that_leaves_the_road_keeps_the_road_in_view(domain):
    # Hard left at full throttle: the car leaves the road about a unit sideways.
    trajectory = domain.rollout(np.tile([1.0, 1.0], 5))
    assert np.abs(trajectory.states[:, 0]).max() > 1.0
    for frame in domain.render(trajectory, width=280, height=350, pixels_per_unit=280):
        road = np.all(frame == (90, 90, 95), axis=-1).mean()
        red = (frame[..., 0] > 180) & (frame[..., 1] < 80) & (frame[..., 2] < 80)
        assert road > 0.02 and red.sum() > 5  # never an all-green frame; the car in sight
