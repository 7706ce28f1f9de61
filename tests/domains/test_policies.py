import tempfile

import numpy as np
import pytest

from dempref.errors import DependencyNotInstalled, InputError

pytest.importorskip("gymnasium")

from dempref.domains.gym_adapter import GymDomain  # noqa: E402
from dempref.domains.policies import learned_reward_env, train_policy  # noqa: E402


def upright_features(observations, actions):
    # cos(theta) is 1 upright; effort is the mean squared torque.
    return np.array([observations[1:, 0].mean(), (actions**2).mean()])


@pytest.fixture(scope="module")
def pendulum():
    domain = GymDomain(
        "Pendulum-v1", upright_features, ("upright", "effort"), horizon=40, n_chunks=4
    )
    yield domain
    domain.close()


@pytest.mark.parametrize("mode", ["increment", "terminal"])
def test_per_step_rewards_sum_to_the_trajectory_reward(pendulum, mode):
    weights = np.array([0.8, -0.6])
    env = learned_reward_env(pendulum, weights, mode=mode)
    env.reset(seed=pendulum.seed)
    params = pendulum.sample_params(1, rng=0)[0]
    _, controls = pendulum.split_params(params[None])
    total, steps = 0.0, 0
    for action in controls[0]:
        _, reward, terminated, truncated, info = env.step(action)
        total += reward
        steps += 1
        if terminated or truncated:
            break
    assert steps == pendulum.horizon and truncated
    expected = weights @ pendulum.features(params)
    assert total == pytest.approx(expected, abs=1e-6)
    assert info["learned_return"] == pytest.approx(expected, abs=1e-6)
    assert np.isfinite(info["true_reward"])
    env.close()


def test_inputs_are_checked(pendulum):
    with pytest.raises(InputError, match="`mode` must be one of"):
        learned_reward_env(pendulum, [1.0, 0.0], mode="dense")
    with pytest.raises(InputError, match="`weights` has 3 values"):
        learned_reward_env(pendulum, [1.0, 0.0, 0.0])


def test_missing_stable_baselines_names_the_extra(pendulum, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_sb3(name, *args, **kwargs):
        if name == "stable_baselines3":
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_sb3)
    with pytest.raises(DependencyNotInstalled, match=r'pip install "dempref\[rl\]"'):
        train_policy(pendulum, [1.0, 0.0], total_timesteps=10)


def test_ppo_trains_under_the_learned_reward_and_reports_a_finite_true_return(
    pendulum, tmp_path, monkeypatch
):
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        pytest.skip('stable-baselines3 is not installed: pip install "dempref[rl]"')
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where SB3 would log by default
    result = train_policy(
        pendulum,
        [0.9, -0.1],
        total_timesteps=1024,
        true_weights=[1.0, 0.0],
        n_eval_episodes=2,
        algorithm_kwargs={"n_steps": 256, "batch_size": 64, "n_epochs": 2},
    )
    assert np.isfinite(result.true_return) and len(result.true_returns) == 2
    assert np.isfinite(result.learned_return) and np.isfinite(result.true_feature_reward)
    assert result.timesteps == 1024
    action, _ = result.model.predict(np.zeros(3, dtype=np.float32), deterministic=True)
    assert action.shape == (1,)
    assert not list(tmp_path.glob("SB3-*"))  # no log folder left behind
