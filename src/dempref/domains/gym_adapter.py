"""A dempref domain around any Gymnasium environment with continuous actions."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from dempref.domains.base import Domain, Trajectory
from dempref.errors import DependencyNotInstalled, InputError
from dempref.util._checks import check_positive_int

try:
    import gymnasium
    from gymnasium import spaces
except ImportError:  # pragma: no cover - exercised only without the extra
    raise DependencyNotInstalled("gymnasium", "domains") from None

FeatureFn = Callable[[np.ndarray, np.ndarray], Any]
EnvFactory = Callable[..., "gymnasium.Env"]


class GymDomain(Domain):
    r"""Any Gymnasium environment with a continuous ``Box`` action space, as a domain.

    ## Description
    Every rollout resets the environment with the same ``seed``, so a
    trajectory is a deterministic function of its controls (for environments
    whose randomness comes from their own ``np_random``). The controls are
    applied for ``horizon`` steps or until the episode terminates or is
    truncated; the trajectory then holds the observations reached.

    ## Parameters
    ``n_chunks`` chunks of one action each, inside the action space's bounds
    (``n_chunks * act_dim`` values); each chunk is held for ``horizon / n_chunks``
    steps (chunks of near-equal length when it does not divide, see
    :meth:`Domain.split_params`).

    ## Features
    ``feature_fn(observations, actions) -> (d,)``, called with the
    observations reached ``(n_steps + 1, obs_dim)``, initial one first, and
    the actions applied ``(n_steps, act_dim)``. Non-``Box`` observations
    (e.g. ``Dict``) are flattened with :func:`gymnasium.spaces.flatten`.
    The function is probed once at construction with the mid-range controls.

    Args:
        env: a registered environment id for :func:`gymnasium.make`, or a
            factory called as ``env(render_mode=..., **env_kwargs)``.
        feature_fn: the feature function Φ, see above.
        feature_names: one name per feature (``d`` of them).
        horizon: control steps ``T`` per trajectory.
        n_chunks: control chunks of a parameter vector, ``1 <= n_chunks <= horizon``.
        seed: reset seed used at every reset.
        env_kwargs: keyword arguments of the environment.
        name: the domain's name (for messages and registries).
        dt: seconds per step for real-time display; default the environment's
            ``dt`` attribute, else ``1 / metadata["render_fps"]``, else 0.05.

    Attributes:
        action_dtype: the action space's dtype; :meth:`make_env` gives a fresh
            environment to step by hand (live teleoperation, policy training).

    Raises:
        InputError: for a non-``Box`` or unbounded action space, bad sizes or
            names, or a feature function that does not return ``d`` finite numbers.

    ## Example
    ```python
    domain = GymDomain(
        "Pendulum-v1",
        lambda obs, act: np.array([obs[:, 0].mean(), (act**2).mean()]),
        ("upright", "effort"),
        horizon=100,
        n_chunks=5,
    )
    features = domain.batch_features(domain.sample_params(10, rng=0))  # (10, 2)
    ```

    ## Version
    * v1: first version.
    """

    name = "gym"
    smooth = False  # contact physics / early episode ends: optimize gradient-free

    def __init__(
        self,
        env: str | EnvFactory,
        feature_fn: FeatureFn,
        feature_names: Sequence[str],
        *,
        horizon: int,
        n_chunks: int,
        seed: int = 0,
        env_kwargs: Mapping[str, Any] | None = None,
        name: str | None = None,
        dt: float | None = None,
    ) -> None:
        # Sizes are instance attributes here; they shadow the ClassVars of `Domain`.
        self.horizon = check_positive_int("horizon", horizon)
        self.n_chunks = check_positive_int("n_chunks", n_chunks)
        if self.n_chunks > self.horizon:
            raise InputError(
                f"`n_chunks` must be at most `horizon` ({self.horizon}); got {self.n_chunks}."
            )
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise InputError(f"`seed` must be a non-negative integer; got {seed!r}.")
        self.seed = int(seed)
        if not callable(feature_fn):
            raise InputError(
                f"`feature_fn` must be callable as feature_fn(observations, actions) -> (d,); "
                f"got {type(feature_fn).__name__}."
            )
        self._feature_fn = feature_fn
        self.feature_names = _check_feature_names(feature_names)
        if not isinstance(env, str) and not callable(env):
            raise InputError(
                f"`env` must be a Gymnasium environment id or a factory returning an "
                f"environment; got {type(env).__name__}."
            )
        self._env_spec = env
        self._env_kwargs = dict(env_kwargs or {})
        self.name = str(name) if name is not None else getattr(env, "__name__", str(env))
        if dt is not None and not (isinstance(dt, int | float) and np.isfinite(dt) and dt > 0):
            raise InputError(f"`dt` must be a positive number of seconds; got {dt!r}.")

        self._env = self.make_env(render_mode=None)
        self._render_env: gymnasium.Env | None = None
        self._core, self._max_steps = _passive_core(self._env)
        try:
            self._check_spaces()
            self.dt = float(dt) if dt is not None else _env_dt(self._env)
            mid = (self.control_low + self.control_high) / 2
            self.trajectory_features(self._rollout(np.tile(mid, (self.horizon, 1))))
        except Exception:
            self.close()
            raise

    # ----- environment ------------------------------------------------------------------
    def make_env(self, *, render_mode: str | None = None) -> gymnasium.Env:
        """A new environment of this domain (the caller closes it), e.g. for live
        teleoperation or policy training. Reset it with ``seed=domain.seed`` to
        start where every rollout starts; cast actions to :attr:`action_dtype`."""
        if isinstance(self._env_spec, str):
            try:
                return gymnasium.make(self._env_spec, render_mode=render_mode, **self._env_kwargs)
            except gymnasium.error.Error as exc:
                raise InputError(
                    f"`env` {self._env_spec!r} could not be made by gymnasium.make ({exc})."
                ) from None
        env = self._env_spec(render_mode=render_mode, **self._env_kwargs)
        if not isinstance(env, gymnasium.Env):
            raise InputError(
                f"the `env` factory must return a gymnasium.Env; got {type(env).__name__}."
            )
        return env

    def _check_spaces(self) -> None:
        action_space = self._env.action_space
        if not isinstance(action_space, spaces.Box) or len(action_space.shape) != 1:
            hint = (
                " LunarLander needs env_kwargs={'continuous': True}."
                if "LunarLander" in str(self._env_spec)
                else ""
            )
            raise InputError(
                f"`env` {self.name!r} must have a continuous 1-D Box action space; got "
                f"{action_space}. Discrete actions cannot be chunked into box parameters.{hint}"
            )
        low = np.asarray(action_space.low, dtype=np.float64)
        high = np.asarray(action_space.high, dtype=np.float64)
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
            raise InputError(
                f"`env` {self.name!r} has an unbounded action space {action_space}; the "
                "parameters need finite bounds. Wrap it, e.g. gymnasium.wrappers.ClipAction "
                "over a bounded Box, or rescale its actions."
            )
        self.control_low, self.control_high = low, high
        self.action_dtype = action_space.dtype
        self._observation_space = self._env.observation_space

    def _observation(self, observation: Any) -> np.ndarray:
        if isinstance(self._observation_space, spaces.Box):
            return np.asarray(observation, dtype=np.float64).ravel()
        return np.asarray(spaces.flatten(self._observation_space, observation), dtype=np.float64)

    # ----- rollouts -------------------------------------------------------------------------
    def rollout_controls(
        self, controls: np.ndarray, *, initial: np.ndarray | None = None
    ) -> Trajectory:
        """Roll out one action per step, ``controls`` ``(n_steps, act_dim)``.

        Fewer than ``horizon`` rows are accepted (a teleoperated episode that
        ended early); the rollout also stops when the episode ends.

        Returns:
            a trajectory with ``states`` ``(k + 1, obs_dim)`` observations,
            ``controls`` ``(k, act_dim)`` applied actions and ``extra`` holding
            ``rewards`` ``(k,)``, ``terminated`` and ``truncated``.
        """
        if initial is not None and np.size(initial) > 0:
            raise InputError(
                f"domain {self.name!r} has no initial-state parameters; got `initial` of size "
                f"{np.size(initial)}. Pass only `controls`."
            )
        return self._rollout(self.check_controls(controls, allow_short=True))

    def _rollout(self, controls: np.ndarray) -> Trajectory:
        """Roll out validated ``controls`` ``(n_steps, act_dim)`` in the rollout env.

        Steps the environment under Gymnasium's passive wrappers (see
        :func:`_passive_core`), with the time limit of ``TimeLimit`` applied here:
        the same trajectory as stepping the wrapped environment, without a wrapper
        call per step.
        """
        env, max_steps = self._core, self._max_steps
        observation, _ = env.reset(seed=self.seed)
        observations = [observation]
        rewards = []
        terminated = truncated = False
        actions = controls.astype(self.action_dtype)
        for count, action in enumerate(actions, start=1):
            observation, reward, terminated, truncated, _ = env.step(action)
            truncated = truncated or (max_steps is not None and count >= max_steps)
            observations.append(observation)
            rewards.append(float(reward))
            if terminated or truncated:
                break
        n_steps = len(rewards)
        if isinstance(self._observation_space, spaces.Box):
            states = np.asarray(observations, dtype=np.float64).reshape(len(observations), -1)
        else:
            states = np.stack([self._observation(o) for o in observations])
        return Trajectory(
            states=states,
            controls=controls[:n_steps].copy(),
            extra={
                "rewards": np.asarray(rewards),
                "terminated": bool(terminated),
                "truncated": bool(truncated),
            },
        )

    def trajectory_features(self, trajectory: Trajectory) -> np.ndarray:
        """``feature_fn(trajectory.states, trajectory.controls)``, checked to be ``(d,)`` finite."""
        raw = self._feature_fn(trajectory.states, trajectory.controls)
        try:
            features = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(
                f"`feature_fn` of domain {self.name!r} must return {self.d} numbers; got "
                f"{type(raw).__name__}."
            ) from None
        if features.shape != (self.d,):
            raise InputError(
                f"`feature_fn` of domain {self.name!r} must return an array of shape "
                f"({self.d},), one value per name in `feature_names`; got shape {features.shape}."
            )
        if not np.all(np.isfinite(features)):
            raise InputError(
                f"`feature_fn` of domain {self.name!r} returned NaN or infinite values "
                f"{features.tolist()} for a trajectory of {len(trajectory.states)} observations; "
                "features must be finite (guard divisions and logs, e.g. of a short episode)."
            )
        return features

    def batch_features(self, params: Any) -> np.ndarray:
        """Features of many parameter vectors, ``(n, n_params)`` -> ``(n, d)``.

        The simulator is stepped in a loop, one trajectory after another, in
        one environment reset with the fixed seed each time.
        """
        _, controls = self.split_params(self.check_params(params))
        return np.stack([self.trajectory_features(self._rollout(row)) for row in controls])

    # ----- picture --------------------------------------------------------------------------
    def render(self, trajectory: Trajectory, *, stride: int = 1) -> list[np.ndarray]:
        """Replay the trajectory's controls in an ``rgb_array`` environment.

        Args:
            trajectory: a rollout of this domain.
            stride: keep every ``stride``-th frame (the last one is always kept).

        Returns:
            frames ``(H, W, 3)`` uint8, the first showing the initial state.
        """
        stride = check_positive_int("stride", stride)
        if self._render_env is None:
            self._render_env = self.make_env(render_mode="rgb_array")
        env = self._render_env
        env.reset(seed=self.seed)
        controls = np.asarray(trajectory.controls).astype(self.action_dtype)
        frames = [env.render()]
        for action in controls:
            _, _, terminated, truncated, _ = env.step(action)
            frames.append(env.render())
            if terminated or truncated:
                break
        kept = frames[::stride]
        if (len(frames) - 1) % stride:
            kept.append(frames[-1])
        return [np.ascontiguousarray(frame[..., :3], dtype=np.uint8) for frame in kept]

    # Simulators do not pickle; a copy sent to a worker process makes its own.
    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_env"] = state["_render_env"] = state["_core"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._env = self.make_env(render_mode=None)
        self._core, self._max_steps = _passive_core(self._env)

    def close(self) -> None:
        """Close the rollout and render environments."""
        for attribute in ("_env", "_render_env"):
            env = getattr(self, attribute, None)
            if env is not None:
                env.close()
                setattr(self, attribute, None)
        self._core = None


def _check_feature_names(feature_names: Any) -> tuple[str, ...]:
    if isinstance(feature_names, str) or not isinstance(feature_names, Sequence):
        raise InputError(
            f"`feature_names` must be a sequence of strings, one per feature; got "
            f"{feature_names!r}."
        )
    names = tuple(feature_names)
    if not names or not all(isinstance(n, str) and n for n in names):
        raise InputError(
            f"`feature_names` must hold at least one non-empty string; got {list(names)!r}."
        )
    if len(set(names)) != len(names):
        duplicates = sorted({n for n in names if names.count(n) > 1})
        raise InputError(f"`feature_names` must be unique; {duplicates} appear more than once.")
    return names


_PASSIVE_WRAPPERS = (
    gymnasium.wrappers.TimeLimit,
    gymnasium.wrappers.OrderEnforcing,
    gymnasium.wrappers.PassiveEnvChecker,
)
"""Wrappers of ``gymnasium.make`` that never change a trajectory: the time limit (applied
by the rollout itself), the reset-before-step check and the API checker."""


def _passive_core(env: gymnasium.Env) -> tuple[gymnasium.Env, int | None]:
    """The environment under the outer :data:`_PASSIVE_WRAPPERS` of ``env``, and the
    smallest ``max_episode_steps`` of the time limits among them (None: no limit).

    A rollout steps it directly: on Lunar Lander these wrappers cost a few percent of
    each step, and the checker's first-step checks run at every reset of a new
    wrapper chain. Any other wrapper (an observation or action wrapper of a factory)
    stays, with everything inside it.
    """
    limit = None
    while isinstance(env, _PASSIVE_WRAPPERS):
        if isinstance(env, gymnasium.wrappers.TimeLimit):
            steps = env._max_episode_steps
            limit = steps if limit is None else min(limit, steps)
        env = env.env
    return env, limit


def _env_dt(env: gymnasium.Env) -> float:
    """Seconds per step: the env's ``dt``, else ``1 / render_fps``, else 0.05."""
    dt = getattr(env.unwrapped, "dt", None)
    if isinstance(dt, int | float) and dt > 0:
        return float(dt)
    fps = (env.metadata or {}).get("render_fps")
    if isinstance(fps, int | float) and fps > 0:
        return 1.0 / float(fps)
    return 0.05
