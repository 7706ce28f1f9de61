"""GymDomain: chunked controls on any Box-action env, early ends, clear errors, render."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from dempref.domains.gym_adapter import GymDomain
from dempref.errors import InputError


class Walk(gym.Env):
    """A 1-D walker with Dict observations that ends once it reaches ``goal``."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, render_mode=None, goal=1.0, unbounded=False):
        self.render_mode = render_mode
        self.goal = goal
        bound = np.inf if unbounded else 1.0
        self.action_space = spaces.Box(-bound, bound, (1,), np.float32)
        self.observation_space = spaces.Dict(
            {
                "position": spaces.Box(-np.inf, np.inf, (1,), np.float64),
                "velocity": spaces.Box(-np.inf, np.inf, (1,), np.float64),
            }
        )

    def _obs(self):
        return {"position": np.array([self.position]), "velocity": np.array([self.velocity])}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.position = float(self.np_random.uniform(-0.05, 0.05))
        self.velocity = 0.0
        return self._obs(), {}

    def step(self, action):
        self.velocity = 0.1 * float(action[0])
        self.position += self.velocity
        return self._obs(), -abs(self.goal - self.position), self.position >= self.goal, False, {}

    def render(self):
        frame = np.zeros((8, 32, 3), np.uint8)
        frame[:, int(np.clip(16 + 10 * self.position, 0, 31))] = 255
        return frame


def walk_features(observations, actions):
    return np.array([observations[-1, 0], float(len(observations))])


def pendulum_features(observations, actions):
    return np.array([observations[:, 0].mean(), (actions**2).mean() if len(actions) else 0.0])


@pytest.fixture(scope="module")
def pendulum():
    domain = GymDomain(
        "Pendulum-v1", pendulum_features, ("upright", "effort"), horizon=20, n_chunks=4, seed=3
    )
    yield domain
    domain.close()


def test_sizes_and_bounds_come_from_the_env(pendulum):
    assert pendulum.name == "Pendulum-v1"
    assert (pendulum.d, pendulum.n_control, pendulum.n_params) == (2, 1, 4)
    assert (pendulum.horizon, pendulum.n_chunks) == (20, 4)
    assert pendulum.dt == pytest.approx(0.05)
    low, high = pendulum.bounds
    np.testing.assert_array_equal(low, [-2.0] * 4)
    np.testing.assert_array_equal(high, [2.0] * 4)


@settings(max_examples=10, deadline=None)
@given(st.lists(st.floats(-2.0, 2.0, allow_nan=False), min_size=4, max_size=4))
def test_chunks_expand_and_features_come_from_feature_fn(pendulum, params):
    trajectory = pendulum.rollout(params)
    assert trajectory.states.shape == (21, 3)
    np.testing.assert_allclose(trajectory.controls[:, 0], np.repeat(params, 5))
    np.testing.assert_allclose(
        pendulum.trajectory_features(trajectory),
        pendulum_features(trajectory.states, trajectory.controls),
    )
    np.testing.assert_allclose(
        pendulum.batch_features(params)[0], pendulum.features(params), rtol=0, atol=0
    )


def test_fixed_reset_seed(pendulum):
    params = np.array([0.5, -1.0, 2.0, 0.0])
    np.testing.assert_array_equal(pendulum.rollout(params).states, pendulum.rollout(params).states)
    other = GymDomain("Pendulum-v1", pendulum_features, ("a", "b"), horizon=20, n_chunks=4, seed=4)
    assert not np.allclose(other.rollout(params).states[0], pendulum.rollout(params).states[0])
    other.close()


def test_uneven_chunks():
    domain = GymDomain(Walk, walk_features, ("end", "n"), horizon=7, n_chunks=3, seed=0)
    _, controls = domain.split_params(np.array([[0.1, 0.2, 0.3]]))
    assert controls.shape == (1, 7, 1)
    assert sorted(set(controls[0, :, 0].tolist())) == [0.1, 0.2, 0.3]
    assert np.all(np.diff(controls[0, :, 0]) >= 0)  # chunks in order


def test_early_termination_and_dict_observations():
    domain = GymDomain(Walk, walk_features, ("end", "n"), horizon=30, n_chunks=3, seed=0)
    assert domain.name == "Walk"
    full_speed = domain.rollout(np.ones(3))
    # 0.1 per step from |x0| <= 0.05: the goal 1.0 is reached after 10 or 11 steps.
    n_steps = len(full_speed.controls)
    assert n_steps in (10, 11)
    assert full_speed.states.shape == (n_steps + 1, 2)  # Dict flattened: position, velocity
    assert full_speed.extra["terminated"] and not full_speed.extra["truncated"]
    assert full_speed.states[-1, 0] >= 1.0
    np.testing.assert_allclose(full_speed.states[1:, 1], 0.1)
    features = domain.trajectory_features(full_speed)
    assert features[1] == n_steps + 1  # the feature function saw only the states reached
    assert domain.trajectory_features(domain.rollout(np.zeros(3)))[1] == 31
    frames = domain.render(full_speed)
    assert len(frames) == n_steps + 1
    domain.close()


def test_truncation_by_time_limit():
    domain = GymDomain(
        "Pendulum-v1",
        pendulum_features,
        ("a", "b"),
        horizon=20,
        n_chunks=2,
        env_kwargs={"max_episode_steps": 7},
    )
    trajectory = domain.rollout(np.zeros(2))
    assert trajectory.states.shape == (8, 3)
    assert trajectory.extra["truncated"]
    domain.close()


def test_render_frames(pendulum):
    trajectory = pendulum.rollout(np.zeros(4))
    frames = pendulum.render(trajectory)
    assert len(frames) == 21
    assert all(f.dtype == np.uint8 and f.shape == (500, 500, 3) for f in frames)
    assert frames[0].std() > 0
    strided = pendulum.render(trajectory, stride=6)  # steps 0, 6, 12, 18 and the last one
    assert len(strided) == 5
    np.testing.assert_array_equal(strided[-1], frames[-1])


def test_discrete_action_space_is_rejected():
    with pytest.raises(InputError, match=r"continuous 1-D Box action space; got Discrete\(2\)"):
        GymDomain("CartPole-v1", pendulum_features, ("a", "b"), horizon=10, n_chunks=2)
    with pytest.raises(InputError, match=r"continuous.: True"):
        GymDomain("LunarLander-v3", pendulum_features, ("a", "b"), horizon=10, n_chunks=2)


def test_unbounded_action_space_is_rejected():
    with pytest.raises(InputError, match=r"unbounded action space"):
        GymDomain(
            Walk,
            walk_features,
            ("a", "b"),
            horizon=10,
            n_chunks=2,
            env_kwargs={"unbounded": True},
        )


@pytest.mark.parametrize(
    ("feature_fn", "message"),
    [
        (lambda o, a: np.zeros(3), r"shape \(2,\), one value per name.*got shape \(3,\)"),
        (lambda o, a: np.zeros((2, 1)), r"got shape \(2, 1\)"),
        (lambda o, a: np.array([np.nan, 0.0]), r"NaN or infinite"),
        (lambda o, a: "two", r"must return 2 numbers"),
    ],
)
def test_bad_feature_function_is_rejected_at_construction(feature_fn, message):
    with pytest.raises(InputError, match=message):
        GymDomain("Pendulum-v1", feature_fn, ("a", "b"), horizon=10, n_chunks=2)


def test_feature_function_failing_later_is_caught():
    def features(observations, actions):  # finite on the probe, NaN for a short episode
        return np.array([1.0, 1.0 if len(observations) > 5 else np.nan])

    domain = GymDomain(Walk, features, ("a", "b"), horizon=10, n_chunks=2)
    short = domain.rollout_controls(np.zeros((2, 1)))
    with pytest.raises(InputError, match=r"NaN.*for a trajectory of 3 observations"):
        domain.trajectory_features(short)
    domain.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"feature_names": ()}, r"at least one non-empty string"),
        ({"feature_names": "ab"}, r"sequence of strings"),
        ({"feature_names": ("a", "a")}, r"must be unique; \['a'\]"),
        ({"horizon": 0}, r"`horizon` must be an integer >= 1; got 0"),
        ({"n_chunks": 11}, r"`n_chunks` must be at most `horizon` \(10\); got 11"),
        ({"seed": -1}, r"`seed` must be a non-negative integer; got -1"),
        ({"feature_fn": 3}, r"`feature_fn` must be callable"),
        ({"env": 3}, r"`env` must be a Gymnasium environment id or a factory"),
        ({"env": lambda render_mode=None: object()}, r"must return a gymnasium.Env"),
        ({"env": "NoSuchEnv-v0"}, r"`env` 'NoSuchEnv-v0' could not be made"),
        ({"dt": -0.1}, r"`dt` must be a positive number of seconds; got -0.1"),
    ],
)
def test_bad_arguments(kwargs, message):
    positional = {
        "env": "Pendulum-v1",
        "feature_fn": pendulum_features,
        "feature_names": ("a", "b"),
    }
    keywords = {"horizon": 10, "n_chunks": 2}
    for key, value in kwargs.items():
        (positional if key in positional else keywords)[key] = value
    with pytest.raises(InputError, match=message):
        GymDomain(*positional.values(), **keywords)


def test_bad_controls(pendulum):
    with pytest.raises(InputError, match=r"no initial-state parameters"):
        pendulum.rollout_controls(np.zeros((20, 1)), initial=np.zeros(1))
    with pytest.raises(InputError, match=r"within the control bounds.*step 2"):
        pendulum.rollout_controls([[0.0], [1.0], [2.5]])
    with pytest.raises(InputError, match=r"within the bounds"):
        pendulum.features([3.0, 0.0, 0.0, 0.0])


def test_close_is_idempotent():
    domain = GymDomain("Pendulum-v1", pendulum_features, ("a", "b"), horizon=5, n_chunks=1)
    domain.render(domain.rollout([0.0]))
    domain.close()
    domain.close()


def wrapped_rollout(domain, params):
    """States, terminated, truncated of ``params`` by stepping a fresh ``make_env()``,
    every wrapper of its chain included (the reference for the rollouts' shortcut)."""
    _, controls = domain.split_params(domain.check_params(params))
    env = domain.make_env()
    try:
        observation, _ = env.reset(seed=domain.seed)
        states, terminated, truncated = [domain._observation(observation)], False, False
        for action in controls[0].astype(domain.action_dtype):
            observation, _, terminated, truncated, _ = env.step(action)
            states.append(domain._observation(observation))
            if terminated or truncated:
                break
    finally:
        env.close()
    return np.stack(states), terminated, truncated


class Doubled(gym.ActionWrapper):
    """A wrapper that changes the trajectory: it must stay in the rollouts."""

    def action(self, action):
        return np.clip(2 * action, -1, 1)


def make_wrapped_case(name):
    if name == "pendulum-time-limit":  # TimeLimit ends it before the horizon
        return GymDomain(
            "Pendulum-v1", pendulum_features, ("a", "b"), horizon=20, n_chunks=4, seed=5,
            env_kwargs={"max_episode_steps": 13},
        )  # fmt: skip
    if name == "own-wrapper":
        return GymDomain(
            lambda render_mode=None: Doubled(Walk(render_mode)), walk_features, ("end", "n"),
            horizon=30, n_chunks=3, seed=1,
        )  # fmt: skip
    pytest.importorskip("Box2D")
    from dempref.domains import make

    return make("lunar_lander")


@pytest.mark.parametrize("name", ["pendulum-time-limit", "own-wrapper", "lunar_lander"])
def test_rollouts_past_the_passive_wrappers_are_those_of_the_wrapped_env(name):
    """Rollouts step the env under TimeLimit, OrderEnforcing and PassiveEnvChecker (with the
    time limit applied by the rollout): the same states, ends and features, on fixed seeds."""
    domain = make_wrapped_case(name)
    try:
        params = domain.sample_params(12, rng=np.random.default_rng(11))
        ends = set()
        for row in params:
            states, terminated, truncated = wrapped_rollout(domain, row)
            trajectory = domain.rollout(row)
            np.testing.assert_array_equal(trajectory.states, states)
            end = (trajectory.extra["terminated"], trajectory.extra["truncated"])
            assert end == (terminated, truncated)
            ends.add(end)
        if name == "pendulum-time-limit":
            assert ends == {(False, True)}
        reference = [domain.trajectory_features(domain.rollout(row)) for row in params]
        np.testing.assert_array_equal(domain.batch_features(params), np.stack(reference))
    finally:
        domain.close()
