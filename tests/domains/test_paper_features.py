"""The authors' feature maps (``features="paper"``): each against a hand calculation."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dempref.domains import domain_class, domain_key, feature_maps, make, names, split_key
from dempref.errors import InputError

DT = 0.1


# ----- the registry ---------------------------------------------------------------------------
def test_variants_are_made_by_feature_map_or_key_and_listed_apart():
    for name in ("lds", "driver", "lunar_lander", "fetch"):
        assert feature_maps(name) == ["default", "paper"]
        assert domain_class(name, features="paper") is domain_class(f"{name}@paper")
        assert domain_class(name, features="paper") is not domain_class(name)
        assert domain_class(name, features="paper").feature_map == "paper"
        assert domain_class(name).feature_map == "default"
    assert all("@" not in n for n in names())
    assert feature_maps("tosser") == ["default"]
    assert split_key(domain_key("driver", "paper")) == ("driver", "paper")
    assert domain_key("driver") == "driver" and split_key("driver") == ("driver", "default")
    paper = make("driver", features="paper")
    assert (paper.name, paper.key) == ("driver", "driver@paper")
    assert make("driver").key == "driver"


def test_unknown_feature_maps_are_refused_with_what_exists():
    with pytest.raises(InputError, match="'tosser' has no 'paper' feature map; it has default"):
        make("tosser", features="paper")
    with pytest.raises(InputError, match="one of default, paper"):
        make("driver", features="authors")
    with pytest.raises(InputError, match="already names the feature map 'paper'"):
        make("driver@paper", features="default")
    with pytest.raises(InputError, match="unknown domain 'nowhere'"):
        make("nowhere", features="paper")


def test_the_default_domains_are_unchanged():
    params = make("driver").sample_params(50, rng=3)
    np.testing.assert_array_equal(
        make("driver", features="default").batch_features(params),
        make("driver").batch_features(params),
    )
    assert type(make("lds", features="default")).__name__ == "LDS"


def test_a_variants_query_set_has_its_own_cache_file_and_identity(tmp_path):
    from dempref.queries.generation import cache_path, cached_query_set, is_valid_set

    assert cache_path("driver@paper", 10, cache_dir=tmp_path) != cache_path(
        "driver", 10, cache_dir=tmp_path
    )
    paper = cached_query_set("driver@paper", 10, jobs=1, cache_dir=tmp_path)
    default = cached_query_set("driver", 10, jobs=1, cache_dir=tmp_path)
    assert paper.metadata["domain"] == "driver@paper"
    assert paper.params.shape == (10, 2, 48) and default.params.shape == (10, 2, 10)
    assert is_valid_set(paper, make("driver@paper"), 10, seed=0)
    assert not is_valid_set(default, make("driver@paper"), 10, seed=0)
    np.testing.assert_allclose(
        paper.features.reshape(-1, 4),
        make("driver@paper").batch_features(paper.params.reshape(-1, 48)),
    )
    with pytest.raises(InputError, match="unknown domain 'tosser@paper'"):
        cached_query_set("tosser@paper", 10, jobs=1, cache_dir=tmp_path)


# ----- Driver -------------------------------------------------------------------------------------
def hand_step(state, steer, acc):
    x, y, theta, v = state
    return (
        x + DT * v * math.cos(theta),
        y + DT * v * math.sin(theta),
        theta + DT * v * steer,
        v + DT * (acc - v),
    )


def hand_terms(robot, other):
    x, y, theta, v = robot
    return (
        math.exp(-30 * min((x - 0.17) ** 2, x**2, (x + 0.17) ** 2)),
        -0.25 * (v + 1) ** 2,
        math.sin(theta),
        math.exp(-(14 * (x - other[0]) ** 2 + 6 * (y - other[1]) ** 2)) - 1,
    )


def hand_query_features(params):
    """Plain-Python rollout of a 48-value query trajectory; sums over s_0 .. s_9."""
    robot, other = tuple(params[0:4]), tuple(params[4:8])
    other_controls, robot_controls = params[8:28], params[28:48]
    sums = [0.0] * 4
    for t in range(10):
        sums = [s + f for s, f in zip(sums, hand_terms(robot, other), strict=True)]
        robot = hand_step(robot, robot_controls[2 * t], robot_controls[2 * t + 1])
        other = hand_step(other, other_controls[2 * t], other_controls[2 * t + 1])
    return sums


def test_driver_query_features_match_a_hand_loop():
    env = make("driver", features="paper")
    params = env.sample_params(6, rng=11)
    expected = np.array([hand_query_features(p) for p in params])
    np.testing.assert_allclose(env.batch_features(params), expected, rtol=1e-12)
    np.testing.assert_allclose(
        [env.trajectory_features(env.rollout(p)) for p in params], expected, rtol=1e-12
    )


def test_driver_query_features_ignore_the_last_control_only():
    env = make("driver", features="paper")
    params = env.sample_params(1, rng=2)[0]
    last, first = params.copy(), params.copy()
    last[46:48] = -last[46:48]  # the robot's control at step 9 moves s_10, which is not scored
    first[28:30] = -first[28:30]
    np.testing.assert_array_equal(env.features(last), env.features(params))
    assert not np.allclose(env.features(first), env.features(params))


def test_driver_demonstration_sums_the_fifty_states_after_the_start():
    env = make("driver", features="paper")
    controls = np.random.default_rng(4).uniform(-1, 1, (50, 2))
    robot, other = (0.0, -0.4, math.pi / 2, 0.4), (0.17, 0.0, math.pi / 2, 0.4)
    sums = [0.0] * 4
    for steer, acc in controls:
        robot, other = hand_step(robot, steer, acc), hand_step(other, 0.0, 0.0)
        sums = [s + f for s, f in zip(sums, hand_terms(robot, other), strict=True)]
    np.testing.assert_allclose(env.demonstration_features(controls), sums, rtol=1e-12)
    trajectory = env.rollout_controls(controls)
    np.testing.assert_allclose(
        trajectory.extra["other_states"][1:, 3], 0.4 * 0.9 ** np.arange(1, 51)
    )
    assert trajectory.extra["kind"] == "demonstration"


def test_driver_rejects_trajectories_it_cannot_score():
    env = make("driver", features="paper")
    with pytest.raises(InputError, match=r"controls of shape \(50, 2\)"):
        env.rollout_controls(np.zeros((10, 2)))
    trajectory = env.rollout(env.sample_params(1, rng=0)[0])
    with pytest.raises(InputError, match="11 states"):
        env.trajectory_features(
            type(trajectory)(
                trajectory.states[:5],
                trajectory.controls[:4],
                {"other_states": trajectory.states[:5]},
            )
        )


def test_driver_gradients_through_the_dynamics_match_finite_differences():
    from scipy.optimize import approx_fprime

    from dempref.domains.paper_driver import car_rollout, paper_step_terms, rollout_vjp

    rng = np.random.default_rng(5)
    weights = rng.normal(size=4)
    other = np.array([0.1, 0.3, 1.4, 0.5])

    def total(z):
        states = car_rollout(z[:4][None], z[4:].reshape(1, 6, 2))
        return float(
            np.sum(paper_step_terms(states, np.broadcast_to(other, states.shape)) @ weights)
        )

    from dempref.domains.paper_driver import paper_step_terms_vjp

    for _ in range(3):
        z = np.concatenate([[0.03, -0.2, 1.5, 0.6], rng.uniform(-1, 1, 12)])
        states = car_rollout(z[:4][None], z[4:].reshape(1, 6, 2))
        grads, _ = paper_step_terms_vjp(
            states, np.broadcast_to(other, states.shape), np.broadcast_to(weights, states.shape)
        )
        d_start, d_controls = rollout_vjp(states, z[4:].reshape(1, 6, 2), grads)
        analytic = np.concatenate([d_start[0], d_controls.ravel()])
        np.testing.assert_allclose(analytic, approx_fprime(z, total, 1e-7), atol=2e-5, rtol=1e-4)


def test_driver_planner_reproduces_the_authors_demonstration_features():
    from dempref.domains.paper_driver import mpc_demonstration

    result = mpc_demonstration([0.5, -0.2, 0.2, -0.7])
    np.testing.assert_allclose(result.features, [49.99, -11.79, 49.99, -48.47], atol=0.01)
    env = make("driver", features="paper")
    np.testing.assert_allclose(env.trajectory_features(result.trajectory), result.features)
    # The planner optimizes: its demonstration is better than driving straight on.
    straight = env.demonstration_features(np.zeros((50, 2)))
    w = np.array([0.5, -0.2, 0.2, -0.7])
    assert result.features @ w > straight @ w


def test_driver_planner_gradient_is_exact():
    from scipy.optimize import check_grad

    from dempref.domains.paper_driver import OTHER_DEMO_START, _mpc_objective

    rng = np.random.default_rng(8)
    w = np.array([0.5, -0.2, 0.2, -0.7]) / np.linalg.norm([0.5, -0.2, 0.2, -0.7])
    state = np.array([0.05, -0.3, 1.5, 0.6])
    for _ in range(3):
        plan = rng.uniform(-0.9, 0.9, 10)
        error = check_grad(
            lambda u: _mpc_objective(u, state, OTHER_DEMO_START, w)[0],
            lambda u: _mpc_objective(u, state, OTHER_DEMO_START, w)[1],
            plan,
            epsilon=1e-7,
        )
        assert error < 1e-4 * max(
            1.0, np.linalg.norm(_mpc_objective(plan, state, OTHER_DEMO_START, w)[1])
        )


# ----- LDS ---------------------------------------------------------------------------------
def hand_lds_features(scalars):
    p = [0.0, 0.0, 0.0]
    v = [0.0, 0.0, 0.0]
    a, b = (1.0, 0.5, 1.2), (1.0, 0.3, 1.5)
    speed, dist = [0.0] * 3, [0.0] * 3
    for t in range(25):
        u = scalars[t] if t < 15 else 0.0
        for k in range(3):
            p[k] += a[k] * v[k]
            v[k] += b[k] * u
            speed[k] += abs(v[k]) / 25
            dist[k] += abs(p[k] - 1) / 25
    c = (0.3805254, 0.11415762, 0.5707881)
    c2 = (4.072655, 0.94199475, 7.10111927)
    out = []
    for k in range(3):
        out += [3 * speed[k] / c[k], 3 * dist[k] / c2[k]]
    return out


def test_lds_paper_layout_matches_a_hand_loop():
    env = make("lds", features="paper")
    assert env.n_params == 15
    low, high = env.bounds
    np.testing.assert_array_equal(high, np.tile([0.1, 0.2, 0.1], 5))
    np.testing.assert_array_equal(low, -high)
    params = env.sample_params(5, rng=1)
    expected = np.array([hand_lds_features(p) for p in params])
    np.testing.assert_allclose(env.batch_features(params), expected, rtol=1e-12)
    np.testing.assert_allclose([env.features(p) for p in params], expected, rtol=1e-12)
    with pytest.raises(InputError, match="within the bounds"):
        env.features(np.full(15, 0.15))  # 0.15 is inside ±0.2 but not ±0.1


@given(arrays(np.float64, 15, elements=st.floats(-0.1, 0.1)))
def test_lds_paper_speed_features_are_one_feature_three_times(scalars):
    """Each speed scale is proportional to its input gain, and one scalar drives all three
    inputs, so the three speed features coincide: a fact of the authors' layout."""
    features = make("lds", features="paper").features(scalars)
    np.testing.assert_allclose(features[[2, 4]], [features[0]] * 2, rtol=1e-6, atol=1e-12)


# ----- Lunar Lander -------------------------------------------------------------------------------
def hand_lander_features(observations):
    n = len(observations)
    pad = angle = velocity = 0.0
    for i, o in enumerate(observations):
        pad += -15 * math.exp(-math.hypot(o[0], o[1])) / n
        angle += 15 * math.exp(-abs(o[4])) / n
        if i > 0:  # the authors' code zeroes the velocity term at the reset state only
            velocity += -10 * math.exp(-math.hypot(o[2], o[3])) / n
    last = observations[-1]
    return [pad, angle, velocity, -30 * math.exp(-math.hypot(last[0], last[1]))]


def test_lander_paper_features_match_a_hand_calculation():
    from dempref.domains.paper_lunar_lander import paper_lander_features

    observations = np.random.default_rng(0).normal(size=(40, 8))
    np.testing.assert_allclose(
        paper_lander_features(observations, np.zeros((39, 2))),
        hand_lander_features(observations),
        rtol=1e-12,
    )


def test_lander_paper_rollout_matches_stepping_gymnasium_by_hand():
    gymnasium = pytest.importorskip("gymnasium")
    env = make("lunar_lander", features="paper")
    assert env.seed == 77
    params = env.sample_params(1, rng=6)[0]
    sim = gymnasium.make("LunarLander-v3", continuous=True, gravity=-10.0, enable_wind=False)
    observation, _ = sim.reset(seed=77)
    observations = [observation]
    for step in range(150):
        chunk = params[2 * (step // 15) : 2 * (step // 15) + 2].astype(np.float32)
        observation, _, terminated, truncated, _ = sim.step(chunk)
        observations.append(observation)
        if terminated or truncated:
            break
    sim.close()
    expected = hand_lander_features(np.asarray(observations, dtype=np.float64))
    np.testing.assert_allclose(env.features(params), expected, rtol=1e-9)
    env.close()


# ----- Fetch -------------------------------------------------------------------------------
def test_fetch_paper_rollout_matches_a_hand_mujoco_loop():
    mujoco = pytest.importorskip("mujoco")
    from dempref.domains.paper_fetch import ARM_JOINTS, ARM_START, build_paper_model

    env = make("fetch", features="paper", n_threads=1)
    assert env.n_params == 35
    params = env.sample_params(1, rng=9)[0]
    params[3] = 2.5  # beyond 1: the environment clips it, as the authors' did

    model = build_paper_model()
    data = mujoco.MjData(model)
    for name, value in {
        "robot0:slide0": 0.4049,
        "robot0:slide1": 0.48,
        "robot0:slide2": 0.0,
    }.items():
        data.qpos[model.joint(name).qposadr[0]] = value
    data.qpos[model.joint("robot0:torso_lift_joint").qposadr[0]] = 0.38
    for name, value in zip(ARM_JOINTS, ARM_START, strict=True):
        data.qpos[model.joint(name).qposadr[0]] = value
    mujoco.mj_forward(model, data)
    gripper = model.body("robot0:gripper_link").id
    grip_site = model.site("robot0:grip").id
    fingers = [
        model.joint(n).qposadr[0]
        for n in ("robot0:l_gripper_finger_joint", "robot0:r_gripper_finger_joint")
    ]
    positions = [data.site_xpos[grip_site].copy()]
    for step in range(150):
        action = np.clip(params[7 * (step // 30) : 7 * (step // 30) + 7], -1, 1)
        data.mocap_pos[0] = data.xpos[gripper] + 0.05 * action[:3]
        data.mocap_quat[0] = data.xquat[gripper] + action[3:]
        mujoco.mj_step(model, data, 5)
        data.qpos[fingers] = 0.0
        mujoco.mj_forward(model, data)
        positions.append(data.site_xpos[grip_site].copy())
    sums = [0.0, 0.0, 0.0]
    for g in positions:
        sums[0] += -25 * math.exp(-math.dist(g, (1.4, 0.5, 0.4))) / 151
        sums[1] += -5 * math.exp(-abs(g[2] - 0.1)) / 151
        sums[2] += 40 * (1 - math.exp(-math.dist(g, (1.55, 0.9, 0.53)))) / 151
    np.testing.assert_allclose(env.features(params), sums, rtol=1e-9)
    np.testing.assert_allclose(positions[0], [1.017, 1.592, 1.552], atol=1e-3)

    clipped = params.copy()
    clipped[3] = 1.0
    np.testing.assert_array_equal(env.features(clipped), env.features(params))
    turned = params.copy()
    turned[3:7] = 0.0  # the quaternion entries turn the gripper, which moves the grip site
    assert not np.allclose(env.features(turned), env.features(params))
    env.close()
