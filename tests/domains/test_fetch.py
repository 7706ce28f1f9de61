"""Tests of the Fetch domains: Gymnasium-faithful stepping, batch path, features, scenes."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")
pytest.importorskip("gymnasium_robotics")

from dempref.domains import make  # noqa: E402
from dempref.domains.base import Trajectory  # noqa: E402
from dempref.errors import InputError  # noqa: E402

fetch = pytest.importorskip("dempref.domains.fetch")


@pytest.fixture(scope="module")
def domain():
    instance = make("fetch")
    yield instance
    instance.close()


@pytest.fixture(scope="module")
def test_domain():
    instance = make("fetch_test")
    yield instance
    instance.close()


def reference_gripper(domain, actions: np.ndarray) -> np.ndarray:
    """Gymnasium's step written out: one mj_step at a time and mj_forward, as in fetch_env.py."""
    model = domain.model
    data = mujoco.MjData(model)
    data.time, data.qpos[:], data.qvel[:] = domain.start
    mujoco.mj_forward(model, data)
    gripper = model.body("robot0:gripper_link").id
    fingers = [model.joint(f"robot0:{side}_gripper_finger_joint").qposadr[0] for side in "lr"]
    path = [data.site("robot0:grip").xpos.copy()]
    for action in actions:
        data.mocap_pos[0] = data.xpos[gripper] + 0.05 * action
        data.mocap_quat[0] = data.xquat[gripper] + np.array([1.0, 0.0, 1.0, 0.0])
        for _ in range(5):  # 5 x 2 ms = 0.01 s per control step
            mujoco.mj_step(model, data)
        data.qpos[fingers] = 0.0
        mujoco.mj_forward(model, data)
        path.append(data.site("robot0:grip").xpos.copy())
    return np.array(path)


def test_sizes(domain):
    assert (domain.d, domain.n_params, domain.horizon, domain.n_chunks) == (3, 15, 150, 5)
    assert domain.dt == pytest.approx(0.01)
    assert domain.model.opt.timestep == 0.002
    _, controls = domain.split_params(np.arange(15.0)[None, :] / 15)
    np.testing.assert_array_equal(controls[0, 29], controls[0, 0])
    np.testing.assert_array_equal(controls[0, 30], np.arange(3, 6) / 15)
    np.testing.assert_array_equal(controls[0, 149], np.arange(12, 15) / 15)


def test_stepper_is_gymnasium_fetch_reach():
    from gymnasium_robotics.envs.fetch.reach import MujocoFetchReachEnv

    env = MujocoFetchReachEnv()
    try:
        observation, _ = env.reset(seed=0)
        # Start state: our setup on the bare reach.xml equals Gymnasium's.
        bare = mujoco.MjModel.from_xml_path(str(fetch._assets_dir() / "reach.xml"))
        fetch.reset_mocap_welds(bare)
        time, qpos, qvel = fetch.FetchStepper(bare, 20).start_state()
        assert time == env.initial_time
        np.testing.assert_array_equal(qpos, env.initial_qpos)
        np.testing.assert_array_equal(qvel, env.initial_qvel)
        # Steps: the same actions give the same gripper positions as env.step.
        actions = np.random.default_rng(0).uniform(-1, 1, (20, 3))
        mine = fetch.FetchStepper(env.model, env.n_substeps).run(copy.copy(env.data), actions)
        theirs = [observation["observation"][:3]]
        for action in actions:
            observation, *_ = env.step(np.append(action, 0.3))  # gripper command is ignored
            theirs.append(observation["observation"][:3])
        np.testing.assert_allclose(mine, np.array(theirs), rtol=0, atol=1e-12)
    finally:
        env.close()


def test_start_is_fetch_reach_start(domain, test_domain):
    np.testing.assert_allclose(domain.start_gripper, [1.3418, 0.7491, 0.5347], atol=1e-3)
    np.testing.assert_array_equal(domain.start_gripper, test_domain.start_gripper)


def test_batch_path_equals_reference_loop(domain):
    params = domain.sample_params(3, rng=7)
    _, controls = domain.split_params(params)
    paths = domain.gripper_paths(params)  # two threads
    for path, actions in zip(paths, controls, strict=True):
        np.testing.assert_allclose(path, reference_gripper(domain, actions), rtol=0, atol=1e-12)


def test_features_formula_and_paths_agree(domain):
    params = domain.sample_params(2, rng=8)
    batch = domain.batch_features(params)
    for row, feature in zip(params, batch, strict=True):
        trajectory = domain.rollout(row)
        assert trajectory.states.shape == (151, 33)
        g = trajectory.states[:, :3]
        raw = np.array(
            [
                np.mean(-25 * np.exp(-np.linalg.norm(g - [1.4, 0.5, 0.4], axis=1))),
                np.mean(-5 * np.exp(-np.abs(g[:, 2] - 0.1))),
                np.mean(40 * (1 - np.exp(-np.linalg.norm(g - [1.55, 0.9, 0.53], axis=1)))),
            ]
        )
        expected = (raw - fetch.FEATURE_MEAN) / fetch.FEATURE_STD
        np.testing.assert_allclose(domain.trajectory_features(trajectory), expected, rtol=1e-12)
        np.testing.assert_allclose(feature, expected, rtol=1e-12)
        # The state columns after the gripper are qpos: the grip site follows from them.
        data = mujoco.MjData(domain.model)
        data.qpos[:] = trajectory.states[-1, 3 : 3 + domain.model.nq]
        mujoco.mj_kinematics(domain.model, data)
        np.testing.assert_allclose(data.site("robot0:grip").xpos, g[-1], atol=1e-12)


def test_features_are_standardized(domain):
    features = domain.batch_features(domain.sample_params(60, rng=9))
    assert np.all(np.abs(features.mean(axis=0)) < 0.6), features.mean(axis=0)
    assert np.all((features.std(axis=0) > 0.5) & (features.std(axis=0) < 2)), features.std(axis=0)


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_action_moves_the_gripper_along_its_axis(domain, axis, sign):
    actions = np.zeros((150, 3))
    actions[:20, axis] = sign
    path = domain.rollout_controls(actions).states[:, :3]
    moved = path[20] - path[0]
    assert sign * moved[axis] > 0.05, moved  # about 1 cm per step in free space
    assert np.all(np.abs(np.delete(moved, axis)) < 0.25 * abs(moved[axis])), moved
    # Zero action re-places the target on the gripper: only joint damping stops the arm.
    np.testing.assert_allclose(path[-1], path[20], atol=0.06)


def test_table_stops_the_gripper_obstacle_does_not(domain):
    down = np.zeros((150, 3))
    down[:, 2] = -1.0
    path = domain.rollout_controls(down).states[:, :3]
    table_top = domain.scene.table_pos[2] + domain.scene.table_half_size[2]
    assert path[-1, 2] > table_top and path[-1, 2] < table_top + 0.05
    # Through the obstacle (which starts right in front of the gripper): +x passes into it.
    forward = np.zeros((150, 3))
    forward[:25, 0] = 1.0
    inside = domain.rollout_controls(forward).states[25, :3]
    low = np.subtract(domain.scene.obstacle_pos, domain.scene.obstacle_half_size)
    high = np.add(domain.scene.obstacle_pos, domain.scene.obstacle_half_size)
    assert np.all((inside > low) & (inside < high)), inside


def test_test_variant_differs_in_goal_and_obstacle(domain, test_domain):
    assert test_domain.name == "fetch_test"
    np.testing.assert_allclose(test_domain.goal, [1.31, 1.06, 0.4])
    np.testing.assert_allclose(test_domain.obstacle, [1.6, 0.4, 0.53])
    np.testing.assert_allclose(domain.goal, [1.4, 0.5, 0.4])
    np.testing.assert_allclose(domain.obstacle, [1.55, 0.9, 0.53])
    for instance, half_size in ((domain, [0.2, 0.2, 0.44]), (test_domain, [0.15, 0.2, 0.22])):
        model = instance.model
        np.testing.assert_allclose(model.geom("obstacle").size, half_size)
        np.testing.assert_allclose(model.body("obstacle").pos, instance.obstacle)
        np.testing.assert_allclose(model.site("goal").pos, instance.goal)
        np.testing.assert_allclose(model.body("table0").pos, [1.5, 0.75, 0.1])
    params = domain.sample_params(2, rng=10)
    # The obstacle is visual, so the arm moves the same; goal and obstacle features differ.
    np.testing.assert_array_equal(domain.gripper_paths(params), test_domain.gripper_paths(params))
    train, test = domain.batch_features(params), test_domain.batch_features(params)
    np.testing.assert_allclose(train[:, 1], test[:, 1])
    assert np.all(np.abs(train[:, [0, 2]] - test[:, [0, 2]]) > 1e-3)


def test_same_params_same_features(domain):
    params = domain.sample_params(4, rng=12)
    once = domain.batch_features(params)
    np.testing.assert_array_equal(once, domain.batch_features(params))
    serial = make("fetch", n_threads=1)
    try:
        np.testing.assert_array_equal(once, serial.batch_features(params))
    finally:
        serial.close()
    np.testing.assert_array_equal(once[1], domain.features(params[1]))


def test_pickles_for_worker_processes(test_domain):
    params = test_domain.sample_params(1, rng=13)
    copy_ = pickle.loads(pickle.dumps(test_domain))
    try:
        assert type(copy_).__name__ == "FetchTest" and copy_.name == "fetch_test"
        np.testing.assert_array_equal(
            copy_.batch_features(params), test_domain.batch_features(params)
        )
    finally:
        copy_.close()


def test_bounds_errors(domain):
    with pytest.raises(InputError, match=r"15 values per trajectory .*got 14"):
        domain.batch_features(np.zeros((1, 14)))
    with pytest.raises(InputError, match="within the bounds"):
        domain.batch_features(np.full(15, 1.01))
    with pytest.raises(InputError, match=r"shape \(150, 3\)"):
        domain.rollout_controls(np.zeros((150, 4)))
    with pytest.raises(InputError, match="no initial-state parameters"):
        domain.rollout_controls(np.zeros((150, 3)), initial=np.zeros(2))
    with pytest.raises(InputError, match="gripper position"):
        domain.trajectory_features(Trajectory(states=np.zeros((5, 2)), controls=np.zeros((4, 3))))


def test_render_frames(test_domain):
    renderer_errors = pytest.importorskip("dempref.domains._mujoco").RenderingUnavailable
    trajectory = test_domain.rollout(test_domain.sample_params(1, rng=1)[0])
    try:
        frames = test_domain.render(trajectory, width=160, height=120)
    except renderer_errors as exc:
        pytest.skip(f"no offscreen OpenGL here: {exc}")
    assert len(frames) == 51  # every 3rd of 151 states at 30 fps
    assert all(f.shape == (120, 160, 3) and f.dtype == np.uint8 for f in frames)
    assert frames[0].std() > 5
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).max() > 0
    test_domain.close()


def test_hull_cap_coarsens_every_collision_mesh_and_checks_its_value():
    build_model, scene = fetch.build_model, fetch.TRAIN_SCENE

    def hull_sizes(model):
        return {
            model.mesh(i).name: int(model.mesh_graph[model.mesh_graphadr[i]])
            for i in range(model.nmesh)
            if model.mesh_graphadr[i] >= 0
        }

    full, capped = (
        hull_sizes(build_model(scene)),
        hull_sizes(build_model(scene, max_hull_vertices=16)),
    )
    assert max(full.values()) > 100  # Gymnasium's hulls: hundreds of vertices
    assert set(capped) == set(full) and max(capped.values()) <= 16
    with pytest.raises(InputError, match="max_hull_vertices"):
        build_model(scene, max_hull_vertices=2)
