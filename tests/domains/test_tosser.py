"""Tests of the tosser domain: native batch rollouts, control schedule, features, rendering."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from dempref.domains import make  # noqa: E402
from dempref.domains.base import Trajectory  # noqa: E402
from dempref.errors import InputError  # noqa: E402

tosser = pytest.importorskip("dempref.domains.tosser")


@pytest.fixture(scope="module")
def domain():
    instance = make("tosser")
    yield instance
    instance.close()


def reference_states(params: np.ndarray) -> np.ndarray:
    """``(1000, 10)`` qpos, qvel after each step, by a plain mj_step loop on the shipped XML."""
    model = mujoco.MjModel.from_xml_path(str(tosser.XML_PATH))
    data = mujoco.MjData(model)
    data.qpos[:] = params[:5]
    rows = []
    for step in range(1000):
        if 150 <= step < 175:
            data.ctrl[:] = params[5:7]
        elif 175 <= step < 200:
            data.ctrl[:] = params[7:9]
        else:
            data.ctrl[:] = 0.0
        mujoco.mj_step(model, data)
        rows.append(np.concatenate([data.qpos, data.qvel]))
    return np.array(rows)


def features_by_hand(after_steps: np.ndarray) -> np.ndarray:
    """The paper's feature formulas, written out on the states after steps 0..999."""
    recorded = after_steps[200:1000]
    z, y, alpha = recorded[:, 2], recorded[:, 3], recorded[:, 4]
    flips = sum(abs(alpha[i] - alpha[i - 1]) for i in range(1, len(alpha)))
    closest = min(abs(y[-1] + 0.9), abs(y[-1] + 1.4))
    return np.array(
        [
            -min(y) / 0.25019166,
            max(z) / 0.18554402,
            flips / (2 * np.pi) / 0.33866545,
            np.exp(-3 * np.sqrt(closest**2 + (z[-1] + 0.85) ** 2)) / 0.17801466,
        ]
    )


def test_sizes_and_bounds(domain):
    assert (domain.d, domain.n_params, domain.horizon, domain.n_initial) == (4, 9, 1000, 5)
    low, high = domain.bounds
    np.testing.assert_allclose(low, [-0.2, -0.785, -0.1, -0.1, -1.5, -1, -1, -1, -1])
    np.testing.assert_allclose(high, [0.2, 0.785, 0.1, -0.07, 1.5, 1, 1, 1, 1])
    assert domain.model.opt.timestep == 0.002
    params = domain.sample_params(500, rng=0)
    assert np.all(params >= low) and np.all(params <= high)


def test_batch_rollout_equals_mj_step_loop(domain):
    params = domain.sample_params(3, rng=11)
    features = domain.batch_features(params)
    for row, feature in zip(params, features, strict=True):
        expected = reference_states(row)
        states = domain.rollout(row).states
        np.testing.assert_allclose(states[1:], expected, rtol=0, atol=1e-12)
        np.testing.assert_allclose(states[0, :5], row[:5])
        np.testing.assert_allclose(feature, features_by_hand(expected), rtol=1e-10)


def test_control_schedule(domain):
    params = np.array([0.1, 0.2, 0.0, -0.08, 0.3, 0.5, -0.25, -0.75, 1.0])
    initial, controls = domain.split_params(params[None, :])
    np.testing.assert_array_equal(initial[0], params[:5])
    assert controls.shape == (1, 1000, 2)
    np.testing.assert_array_equal(controls[0, :150], 0.0)
    np.testing.assert_array_equal(controls[0, 150:175], np.tile([0.5, -0.25], (25, 1)))
    np.testing.assert_array_equal(controls[0, 175:200], np.tile([-0.75, 1.0], (25, 1)))
    np.testing.assert_array_equal(controls[0, 200:], 0.0)
    # In the simulation: other controls change nothing before step 150, then do.
    other = params.copy()
    other[5:] = [-1.0, 1.0, 1.0, -1.0]
    first, second = domain.rollout(params), domain.rollout(other)
    np.testing.assert_array_equal(first.states[:151], second.states[:151])
    assert np.abs(first.states[160] - second.states[160]).max() > 1e-3
    np.testing.assert_array_equal(first.controls, controls[0])


def test_trajectory_features_use_steps_200_to_999(domain):
    states = np.zeros((1001, 10))
    states[:, 3] = -0.5  # capsule_y lies at -0.5 m ...
    states[200, 3] = -3.0  # ... but after step 199 (not recorded) it was far out,
    states[201, 3] = -2.0  # and after step 200 (recorded) at -2 m.
    states[200, 2] = 2.0  # z spike outside the window
    states[600, 2] = 0.3
    states[700:, 4] = 1.0  # one jump of the roll by 1 rad inside the window
    states[-1, 2:4] = [-0.85, -1.4]  # last state: lying in the far basket
    got = domain.trajectory_features(Trajectory(states=states, controls=np.zeros((1000, 2))))
    expected = [2.0 / 0.25019166, 0.3 / 0.18554402, 1 / (2 * np.pi) / 0.33866545, 1 / 0.17801466]
    np.testing.assert_allclose(got, expected)


def test_features_are_of_order_one(domain):
    features = domain.batch_features(domain.sample_params(300, rng=3))
    assert np.all(np.isfinite(features))
    mean, std = features.mean(axis=0), features.std(axis=0)
    assert np.all(std > 0.2) and np.all(std < 3), std
    # range, flips and basket: DemPref's constants give means near 1 ...
    assert np.all((mean[[0, 2, 3]] > 0.3) & (mean[[0, 2, 3]] < 3)), mean
    # ... altitude is offset (the capsule rarely rises above its start after step 200).
    assert -5 < mean[1] < 2, mean


def test_same_params_same_features_whatever_the_batching(domain):
    params = domain.sample_params(12, rng=4)
    once = domain.batch_features(params)
    np.testing.assert_array_equal(once, domain.batch_features(params))
    serial = make("tosser", n_threads=1, batch_size=5)
    try:
        np.testing.assert_array_equal(once, serial.batch_features(params))
    finally:
        serial.close()
    np.testing.assert_array_equal(once[4], domain.features(params[4]))
    np.testing.assert_array_equal(once[:1], domain.batch_features(params[0]))


def test_pickles_for_worker_processes(domain):
    params = domain.sample_params(2, rng=6)
    copy = pickle.loads(pickle.dumps(domain))
    try:
        assert (copy.n_threads, copy.batch_size) == (domain.n_threads, domain.batch_size)
        np.testing.assert_array_equal(copy.batch_features(params), domain.batch_features(params))
    finally:
        copy.close()


def test_bounds_errors(domain):
    with pytest.raises(InputError, match=r"9 values per trajectory .*got 8"):
        domain.batch_features(np.zeros((2, 8)))
    outside = domain.sample_params(1, rng=0)
    outside[0, 3] = 0.0  # capsule_y must lie in [-0.1, -0.07]
    with pytest.raises(InputError, match="within the bounds"):
        domain.batch_features(outside)
    with pytest.raises(InputError, match=r"shape \(1000, 2\)"):
        domain.rollout_controls(np.zeros((999, 2)))
    with pytest.raises(InputError, match=r"within \[-1, 1\]"):
        domain.rollout_controls(np.full((1000, 2), 1.5))
    with pytest.raises(InputError, match="`initial`.*within the bounds"):
        domain.rollout_controls(np.zeros((1000, 2)), initial=np.zeros(5))
    with pytest.raises(InputError, match="NaN"):
        domain.batch_features(np.full(9, np.nan))


def test_rollout_controls_default_initial(domain):
    trajectory = domain.rollout_controls(np.zeros((1000, 2)))
    assert trajectory.states.shape == (1001, 10)
    np.testing.assert_allclose(trajectory.states[0, :5], [0, 0, 0, -0.085, 0])
    assert trajectory.states[-1, 2] < -0.5  # the capsule fell


def test_render_frames(domain):
    renderer_errors = pytest.importorskip("dempref.domains._mujoco").RenderingUnavailable
    trajectory = domain.rollout(domain.sample_params(1, rng=2)[0])
    try:
        frames = domain.render(trajectory, width=160, height=120, fps=30)
    except renderer_errors as exc:
        pytest.skip(f"no offscreen OpenGL here: {exc}")
    assert len(frames) == 59  # every 17th of 1001 states
    assert all(f.shape == (120, 160, 3) and f.dtype == np.uint8 for f in frames)
    assert frames[0].std() > 5  # not a blank image
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).max() > 0  # the capsule moved
    assert len(domain.render(trajectory, width=160, height=120, fps=10)) == 21
    with pytest.raises(InputError, match="camera"):
        domain.render(trajectory, width=160, height=120, camera="nope")
    domain.close()
    assert len(domain.render(trajectory, width=80, height=60, fps=5)) == 11  # remade after close
