"""Lunar Lander: Gymnasium's continuous Box2D lander, as a :class:`GymDomain`."""

from __future__ import annotations

import numpy as np

from dempref.domains.base import Notable, Presentation, Reading, Trajectory
from dempref.domains.gym_adapter import GymDomain

ENV_ID = "LunarLander-v3"
# Pinned so that a change of Gymnasium's defaults cannot silently change the domain.
# The physics is Gymnasium's: 50 frames per second (0.02 s per step), gravity in
# Box2D units (m/s²), no wind.
ENV_KWARGS = {"continuous": True, "gravity": -10.0, "enable_wind": False}
FEATURE_NAMES = ("pad_distance", "angle", "velocity", "final_distance")
VELOCITY_QUIET_FRACTION = 0.2  # velocity is not scored over the first 20 % of the states

# Standardization: feature = (raw - FEATURE_MEAN) / FEATURE_STD, with the mean and
# the (population, ddof=0) standard deviation of the raw features of 2,000
# trajectories whose parameters are uniform in the box, drawn with
# `LunarLander(seed=0).sample_params(2000, rng=0)` (reset seed 0).
# Re-measure with `python benchmarks/measure_lander_constants.py`.
# (Gymnasium 1.4.0, Box2D 2.3.10; 98 % of these episodes end early, after 74 steps on average.)
FEATURE_MEAN = np.array([-6.34069194, 10.261845, -2.5482048, -18.67583223])
FEATURE_STD = np.array([0.85104137, 2.05415277, 0.6494505, 4.93540003])


PAD_HALF_WIDTH = 0.2  # observation units: the pad spans x = -0.2 .. 0.2 (of the half-screen)


def _raw(index: int, feature: np.ndarray) -> np.ndarray:
    return np.asarray(feature) * FEATURE_STD[index] + FEATURE_MEAN[index]


def _pad_distance(feature: np.ndarray) -> np.ndarray:
    """``pad_distance`` -> distance from the pad, in half-screens (the observation's unit)."""
    return -np.log(np.clip(-_raw(0, feature) / 15.0, 1e-12, 1.0))


def _tilt(feature: np.ndarray) -> np.ndarray:
    """``angle`` -> tilt from upright, in degrees."""
    return np.degrees(-np.log(np.clip(_raw(1, feature) / 15.0, 1e-12, 1.0)))


def _final_distance(feature: np.ndarray) -> np.ndarray:
    """``final_distance`` -> distance from the pad at the end, in half-screens."""
    return -np.log(np.clip(-_raw(3, feature) / 30.0, 1e-12, 1.0))


def raw_features(observations: np.ndarray) -> np.ndarray:
    r"""Unstandardized lander features ``(4,)`` of observations ``(n_states, 8)``.

    With ``r = \sqrt{o_0^2 + o_1^2}`` (distance to the pad) and
    ``s = \sqrt{o_2^2 + o_3^2}`` (speed), averaged over the states (the initial
    one included): pad distance ``-15 e^{-r}``, angle ``15 e^{-|o_4|}``,
    velocity ``-10 e^{-s}`` (0 on the first ``floor(0.2 · n_states)`` states),
    and final distance ``-30 e^{-r}`` of the last state.
    """
    distance = np.hypot(observations[:, 0], observations[:, 1])
    speed = np.hypot(observations[:, 2], observations[:, 3])
    velocity = -10.0 * np.exp(-speed)
    velocity[: int(VELOCITY_QUIET_FRACTION * len(observations))] = 0.0
    return np.array(
        [
            np.mean(-15.0 * np.exp(-distance)),
            np.mean(15.0 * np.exp(-np.abs(observations[:, 4]))),
            np.mean(velocity),
            -30.0 * np.exp(-distance[-1]),
        ]
    )


def lander_features(observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Standardized lander features ``(4,)``: ``(raw_features - FEATURE_MEAN) / FEATURE_STD``."""
    return (raw_features(observations) - FEATURE_MEAN) / FEATURE_STD


class LunarLander(GymDomain):
    r"""Gymnasium's continuous Lunar Lander, with the same terrain and push every time.

    ## Description
    ``LunarLander-v3`` with ``continuous=True``, reset with the fixed ``seed``
    at every rollout, so the terrain, the initial push and the engines'
    dispersion are the same for every trajectory. Observations are
    ``(x, y, vx, vy, angle, angular velocity, left leg contact, right leg
    contact)``, with the pad at the origin. ``T = 150`` steps of 0.02 s (3 s).
    The episode ends early when the lander crashes, flies off the screen or
    comes to rest; the trajectory then holds the states reached.

    ## Parameters
    20 values: 10 chunks of ``(main, lateral)`` engine commands in
    ``[-1, 1]``, each held for 15 steps (main engine off below 0; lateral
    engines fire beyond ±0.5).

    ## Features
    ``d = 4``, from the observations ``o`` (initial one included), averaged
    over the states: pad distance ``-15 exp(-‖(o0, o1)‖)``, angle
    ``15 exp(-|o4|)``, velocity ``-10 exp(-‖(o2, o3)‖)`` set to 0 over the
    first 20 % of the states, final distance ``-30 exp(-‖(o0, o1)‖)`` of the
    final state. Each is then standardized, ``(raw - mean) / std``, with
    constants measured on 2,000 uniform-random trajectories (``FEATURE_MEAN``,
    ``FEATURE_STD``), so that random trajectories have features of mean 0
    and standard deviation 1 (exactly so for ``seed=0``, roughly for other
    seeds).

    Args:
        seed: reset seed used at every reset.

    ## Version
    * v1: the DemPref paper's Lunar Lander on Gymnasium 1.4 ``LunarLander-v3``.
    """

    name = "lunar_lander"
    title = "Lunar Lander"
    presentation = Presentation(
        drawer="lander",  # the page draws the poses replayed on the server
        drawn_size=(440, 330),
        live="lander",
        # the app's tuned epsilons (dempref.app.facts.default_costs says how they were tuned)
        default_cost={"linear": 0.1759, "gp": 0.2398},
    )
    feature_names = FEATURE_NAMES
    horizon = 150
    dt = 0.02  # s per step (Gymnasium's 50 FPS)
    n_chunks = 10
    control_low = np.array([-1.0, -1.0])
    control_high = np.array([1.0, 1.0])
    teleoperation = "server"  # Box2D runs on the server (dempref.app.teleop)
    phrases = {
        "pad_distance": (
            "stays further from the landing pad on average",
            "stays closer to the landing pad on average",
        ),
        "angle": ("stays more upright", "tilts more"),  # 15 exp(-|angle|): larger is upright
        "velocity": ("moves faster", "moves slower"),
        "final_distance": ("ends further from the landing pad", "ends closer to the landing pad"),
    }
    display_names = {
        "pad_distance": "distance from the landing pad",
        "angle": "staying upright",
        "velocity": "speed",
        "final_distance": "final distance from the landing pad",
    }
    # Velocity's observation units mix the screen's axes and the frame rate: it is read
    # by its rank among the robot's random tries instead.
    readings = {
        "pad_distance": Reading("distance from the pad", "half-screens", _pad_distance),
        "angle": Reading("tilt", "°", _tilt),
        "final_distance": Reading("final distance from the pad", "half-screens", _final_distance),
    }
    reference_weights = (-0.4, 0.4, -0.2, -0.7)  # the paper's demonstration runs

    def notable(self, trajectory: Trajectory) -> list[Notable]:
        """How the flight ends, when it ends early: it crashes, flies off the screen,
        or comes to rest on the pad or off it (Gymnasium's final reward of -100 or +100)."""
        rewards = np.asarray(trajectory.extra.get("rewards", ()))
        if not trajectory.extra.get("terminated") or not len(rewards):
            return []
        final = np.asarray(trajectory.states)[-1]
        time = len(rewards) * self.dt
        if rewards[-1] <= -100:
            if abs(final[0]) >= 1.0:
                return [Notable("off_screen", "flies off the screen", time)]
            return [Notable("crash", "crashes", time)]
        on_pad = abs(final[0]) < PAD_HALF_WIDTH
        if on_pad:
            return [Notable("landed", "lands on the pad", time)]
        return [Notable("landed_off", "lands away from the pad", time)]

    def __init__(self, *, seed: int = 0) -> None:
        super().__init__(
            ENV_ID,
            lander_features,
            FEATURE_NAMES,
            horizon=LunarLander.horizon,
            n_chunks=LunarLander.n_chunks,
            seed=seed,
            env_kwargs=ENV_KWARGS,
            name=LunarLander.name,
            dt=LunarLander.dt,
        )
