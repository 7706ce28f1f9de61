r"""Policies from learned rewards: reinforcement learning under ``w . Phi`` (Stable-Baselines3).

Besides trajectory optimization (:mod:`dempref.domains.trajopt`), a learned reward can
train a policy for a Gymnasium domain (:class:`dempref.domains.gym_adapter.GymDomain`).
The learned reward is a *trajectory* reward :math:`w \cdot \Phi(\xi)`, where
:math:`\Phi` is the domain's feature function of the whole episode (means,
finals, maxima of the observations and actions). An RL algorithm needs a
reward per step; :class:`LearnedRewardWrapper` offers two conversions:

* ``"increment"`` (default): the reward of step ``t`` is the change of the
  learned reward of the episode so far,
  :math:`r_t = w \cdot \Phi(\xi_{0:t}) - w \cdot \Phi(\xi_{0:t-1})`
  (with :math:`w \cdot \Phi(\xi_{0:0}) := 0` before the first step). The
  returns telescope: the undiscounted return of an episode is exactly
  :math:`w \cdot \Phi(\xi)`, and the agent gets dense feedback (for a
  running-mean feature, the step's deviation from the mean so far). It
  costs one feature evaluation per step, ``O(T)`` each.
* ``"terminal"``: 0 at every step and :math:`w \cdot \Phi(\xi)` at the last
  one (sparse, but exact and cheap).

Episodes end when the environment ends them or after the domain's
``horizon`` steps, so the features are those of the domain's trajectories.
The environment's own reward is kept in ``info["true_reward"]``; the *true
return* reported by :func:`train_policy` is the sum of the environment's
reward over evaluation episodes (the task's own measure), and, when true
weights are given, the true feature reward :math:`w^* \cdot \Phi(\xi)`.

Needs the ``rl`` extra (``pip install "dempref[rl]"``: Stable-Baselines3 and
CPU PyTorch); torch runs on one thread (``torch.set_num_threads(1)``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dempref.errors import DependencyNotInstalled, InputError
from dempref.util._checks import as_float_array, check_choice, check_positive_int

REWARD_MODES = ("increment", "terminal")
"""How a trajectory-level reward becomes per-step rewards; see the module docstring."""

ALGORITHMS = ("PPO", "SAC")
"""Stable-Baselines3 algorithms :func:`train_policy` can use."""


def _gymnasium() -> Any:
    try:
        import gymnasium
    except ImportError:  # pragma: no cover - gymnasium is a core dependency of the domains
        raise DependencyNotInstalled("gymnasium", "domains") from None
    return gymnasium


def _sb3() -> Any:
    try:
        import stable_baselines3
        import torch
    except ImportError:
        raise DependencyNotInstalled("stable-baselines3", "rl") from None
    torch.set_num_threads(1)
    return stable_baselines3


def _flatten(space: Any, observation: Any) -> np.ndarray:
    spaces = _gymnasium().spaces
    if isinstance(space, spaces.Box):
        return np.asarray(observation, dtype=np.float64).ravel()
    return np.asarray(spaces.flatten(space, observation), dtype=np.float64)


def _make_wrapper_class() -> type:
    gymnasium = _gymnasium()
    from dempref.domains.base import Trajectory

    class LearnedRewardWrapper(gymnasium.Wrapper):
        """The domain's environment with the learned reward ``w . Phi`` in place of its own.

        Args:
            env: an environment of the domain (same observations and actions).
            domain: the :class:`GymDomain` whose ``trajectory_features`` define Φ.
            weights: ``(d,)`` learned reward weights.
            mode: ``"increment"`` or ``"terminal"`` (module docstring).
        """

        def __init__(self, env: Any, domain: Any, weights: np.ndarray, mode: str) -> None:
            super().__init__(env)
            self.domain = domain
            self.weights = weights
            self.mode = mode
            self._observations: list[np.ndarray] = []
            self._actions: list[np.ndarray] = []
            self._previous = 0.0

        def learned_reward(self) -> float:
            """``w . Phi`` of the episode so far."""
            trajectory = Trajectory(
                states=np.stack(self._observations), controls=np.stack(self._actions)
            )
            return float(self.weights @ self.domain.trajectory_features(trajectory))

        def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
            observation, info = self.env.reset(**kwargs)
            self._observations = [_flatten(self.env.observation_space, observation)]
            self._actions = []
            self._previous = 0.0
            return observation, info

        def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
            clipped = np.clip(action, self.env.action_space.low, self.env.action_space.high)
            observation, true_reward, terminated, truncated, info = self.env.step(clipped)
            self._observations.append(_flatten(self.env.observation_space, observation))
            self._actions.append(np.asarray(clipped, dtype=np.float64).ravel())
            truncated = truncated or len(self._actions) >= self.domain.horizon
            info = dict(info, true_reward=float(true_reward))
            done = terminated or truncated
            if self.mode == "increment" or done:
                total = self.learned_reward()
                reward = total - self._previous if self.mode == "increment" else total
                self._previous = total
                if done:
                    info["learned_return"] = total
            else:
                reward = 0.0
            return observation, float(reward), terminated, truncated, info

    return LearnedRewardWrapper


def learned_reward_env(domain: Any, weights: Any, *, mode: str = "increment") -> Any:
    """A fresh environment of ``domain`` whose reward is the learned ``w . Phi``.

    Args:
        domain: a :class:`~dempref.domains.gym_adapter.GymDomain`.
        weights: ``(d,)`` learned weights.
        mode: ``"increment"`` or ``"terminal"``.
    """
    check_choice("mode", mode, REWARD_MODES)
    w = as_float_array("weights", weights, ndim=1, shape_hint=f"({domain.d},)")
    if len(w) != domain.d:
        raise InputError(
            f"`weights` has {len(w)} values but domain {domain.name!r} has d = {domain.d}."
        )
    make_env = getattr(domain, "make_env", None)
    if make_env is None:
        raise InputError(
            f"policies are trained on Gymnasium domains (GymDomain); {domain.name!r} is a "
            f"{type(domain).__name__}."
        )
    return _make_wrapper_class()(make_env(render_mode=None), domain, w, mode)


@dataclass
class PolicyResult:
    """A trained policy and how well it does.

    Attributes:
        model: the Stable-Baselines3 model (``model.predict(obs)``).
        true_return: mean over evaluation episodes of the environment's own return.
        true_returns: per evaluation episode.
        learned_return: mean ``w . Phi`` of the evaluation episodes.
        true_feature_reward: mean ``w* . Phi`` when true weights were given.
        timesteps: environment steps of training.
        seconds: training time.
    """

    model: Any
    true_return: float
    true_returns: list[float]
    learned_return: float
    true_feature_reward: float | None
    timesteps: int
    seconds: float
    settings: dict[str, Any] = field(default_factory=dict)


def train_policy(
    domain: Any,
    weights: Any,
    *,
    algorithm: str = "PPO",
    total_timesteps: int = 50_000,
    mode: str = "increment",
    true_weights: Any = None,
    n_eval_episodes: int = 5,
    seed: int = 0,
    algorithm_kwargs: dict[str, Any] | None = None,
) -> PolicyResult:
    """Train a policy under the learned reward and report its true return.

    Args:
        domain: a :class:`~dempref.domains.gym_adapter.GymDomain`.
        weights: ``(d,)`` learned reward weights (e.g. ``samples.mean_direction()``).
        algorithm: ``"PPO"`` or ``"SAC"``.
        total_timesteps: training budget in environment steps.
        mode: per-step reward conversion, ``"increment"`` or ``"terminal"``.
        true_weights: ``(d,)`` to also report ``w* . Phi`` of the policy's episodes.
        n_eval_episodes: deterministic evaluation episodes, reset seeds
            ``seed + 1000 + i``.
        seed: seed of the algorithm and of the training environment.
        algorithm_kwargs: passed to the algorithm (e.g. ``n_steps``, ``batch_size``).

    Raises:
        DependencyNotInstalled: without Stable-Baselines3 (``pip install "dempref[rl]"``).
    """
    check_choice("algorithm", algorithm, ALGORITHMS)
    check_positive_int("total_timesteps", total_timesteps)
    check_positive_int("n_eval_episodes", n_eval_episodes)
    w_true = None
    if true_weights is not None:
        w_true = as_float_array("true_weights", true_weights, ndim=1, shape_hint=f"({domain.d},)")
    sb3 = _sb3()
    env = learned_reward_env(domain, weights, mode=mode)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    cls = getattr(sb3, algorithm)
    options = {"verbose": 0, "device": "cpu", "seed": seed, **(algorithm_kwargs or {})}
    model = cls("MlpPolicy", env, **options)
    if not options["verbose"] and options.get("tensorboard_log") is None:
        # SB3's default logger makes an empty SB3-<time> folder per run in the temporary
        # directory; log nowhere.
        from stable_baselines3.common.logger import Logger

        model.set_logger(Logger(folder=None, output_formats=[]))
    start = time.perf_counter()
    model.learn(total_timesteps=total_timesteps)
    seconds = time.perf_counter() - start

    returns, learned, true_features = [], [], []
    for episode in range(n_eval_episodes):
        observation, _ = env.reset(seed=seed + 1000 + episode)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(observation, deterministic=True)
            observation, _, terminated, truncated, info = env.step(action)
            total += info["true_reward"]
            done = terminated or truncated
        returns.append(total)
        learned.append(info["learned_return"])
        if w_true is not None:
            true_features.append(float(w_true @ _episode_features(env)))
    env.close()
    return PolicyResult(
        model=model,
        true_return=float(np.mean(returns)),
        true_returns=[float(r) for r in returns],
        learned_return=float(np.mean(learned)),
        true_feature_reward=float(np.mean(true_features)) if true_features else None,
        timesteps=int(total_timesteps),
        seconds=seconds,
        settings={"algorithm": algorithm, "mode": mode, "seed": seed, **options},
    )


def _episode_features(env: Any) -> np.ndarray:
    from dempref.domains.base import Trajectory

    trajectory = Trajectory(states=np.stack(env._observations), controls=np.stack(env._actions))
    return env.domain.trajectory_features(trajectory)
