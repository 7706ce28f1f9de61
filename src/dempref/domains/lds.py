"""LDS: three decoupled double integrators whose features are their states."""

from __future__ import annotations

from typing import Any

import numpy as np

from dempref.domains.base import Domain, Presentation, Reading, Trajectory
from dempref.errors import DependencyNotInstalled, InputError

# Dimensionless system: one "step" is the unit of time.
POSITION_GAIN = np.array([1.0, 0.5, 1.2])  # position change per unit of velocity per step
INPUT_GAIN = np.array([1.0, 0.3, 1.5])  # velocity change per unit of input per step
TARGET_POSITION = 1.0  # the dist features measure |p_k - 1|
SPEED_SCALE = np.array([0.3805254, 0.11415762, 0.5707881])  # c_k, the authors' speed scales
DIST_SCALE = np.array([4.072655, 0.94199475, 7.10111927])  # c'_k, the authors' distance scales

# Trajectories per block in `batch_features`, so that memory stays bounded.
_BLOCK = 65_536


def _reading(scale: float) -> object:
    """A feature ``3 mean|q| / c`` -> ``mean|q|``."""
    return lambda feature: np.asarray(feature) * scale / 3.0


def _lds_features(mean_abs_speed: np.ndarray, mean_abs_dist: np.ndarray) -> np.ndarray:
    """Interleave ``(n, 3)`` means of |v_k| and |p_k - 1| into ``(n, 6)`` scaled features."""
    speed = 3.0 * mean_abs_speed / SPEED_SCALE
    dist = 3.0 * mean_abs_dist / DIST_SCALE
    return np.stack([speed, dist], axis=2).reshape(len(speed), 6)


class LDS(Domain):
    r"""A linear dynamical system: three double integrators with different gains.

    ## Description
    The state is ``[p1, v1, p2, v2, p3, v3]``, starting at 0, and the input
    ``u`` is 3-D. Each step moves the positions first, with the old velocities,
    then the velocities:

    $$p_k \leftarrow p_k + a_k v_k,\qquad v_k \leftarrow v_k + b_k u_k,$$

    with ``a = (1, 0.5, 1.2)`` and ``b = (1, 0.3, 1.5)``, for ``T = 25`` steps.

    ## Parameters
    15 values: 5 chunks of ``(u1, u2, u3)``, each held for 5 steps, with
    ``u1 ∈ [-0.1, 0.1]``, ``u2 ∈ [-0.2, 0.2]``, ``u3 ∈ [-0.1, 0.1]``.

    ## Features
    ``d = 6``, means over the 25 post-step states, in the order
    ``[speed1, dist1, speed2, dist2, speed3, dist3]``:
    ``speed_k = 3·mean|v_k| / c_k`` and ``dist_k = 3·mean|p_k - 1| / c'_k`` with
    ``c = (0.3805254, 0.11415762, 0.5707881)`` and
    ``c' = (4.072655, 0.94199475, 7.10111927)``.

    ## Version
    * v1: the DemPref paper's LDS; each chunk holds 3 independent inputs (the original
      code held one scalar on all inputs).
    """

    name = "lds"
    title = "LDS: three linear systems"
    presentation = Presentation(
        drawer="state-plots",  # static/lds.js plots the states
        drawn_size=(440, 400),
        # the app's tuned epsilons (dempref.app.facts.default_costs says how they were tuned)
        default_cost={"linear": 0.3089, "gp": 0.2444},
    )
    feature_names = ("speed1", "dist1", "speed2", "dist2", "speed3", "dist3")
    horizon = 25
    dt = 0.2  # s per step, only the pace of display: the system itself is dimensionless
    n_chunks = 5
    control_low = np.array([-0.1, -0.2, -0.1])
    control_high = np.array([0.1, 0.2, 0.1])
    speed = "fast"  # features vectorized over trajectories
    phrases = {
        "speed1": ("moves system 1 faster", "moves system 1 slower"),
        "dist1": ("keeps system 1 further from its target", "keeps system 1 closer to its target"),
        "speed2": ("moves system 2 faster", "moves system 2 slower"),
        "dist2": ("keeps system 2 further from its target", "keeps system 2 closer to its target"),
        "speed3": ("moves system 3 faster", "moves system 3 slower"),
        "dist3": ("keeps system 3 further from its target", "keeps system 3 closer to its target"),
    }

    display_names = {
        **{f"speed{k}": f"speed of system {k}" for k in (1, 2, 3)},
        **{f"dist{k}": f"distance of system {k} from its target" for k in (1, 2, 3)},
    }
    readings = {
        **{
            f"speed{k}": Reading(f"mean speed of system {k}", "per step", _reading(c))
            for k, c in zip((1, 2, 3), SPEED_SCALE, strict=True)
        },
        **{  # each system starts at 0, one unit from its target at 1
            f"dist{k}": Reading(
                f"mean distance of system {k} from its target", "times its start's", _reading(c)
            )
            for k, c in zip((1, 2, 3), DIST_SCALE, strict=True)
        },
    }

    # ----- dynamics -------------------------------------------------------------------
    def rollout_controls(
        self, controls: np.ndarray, *, initial: np.ndarray | None = None
    ) -> Trajectory:
        """Roll out ``controls`` ``(25, 3)`` into states ``(26, 6)`` (initial state first)."""
        if initial is not None and np.size(initial) > 0:
            raise InputError(
                f"domain 'lds' has no initial-state parameters; got `initial` of size "
                f"{np.size(initial)}. Pass only `controls`."
            )
        controls = self.check_controls(controls)
        positions = np.zeros((self.horizon + 1, 3))
        velocities = np.zeros((self.horizon + 1, 3))
        for t in range(self.horizon):
            positions[t + 1] = positions[t] + POSITION_GAIN * velocities[t]
            velocities[t + 1] = velocities[t] + INPUT_GAIN * controls[t]
        states = np.stack([positions, velocities], axis=2).reshape(self.horizon + 1, 6)
        return Trajectory(states=states, controls=controls)

    # ----- features ---------------------------------------------------------------------
    def trajectory_features(self, trajectory: Trajectory) -> np.ndarray:
        """Features ``(6,)`` of a trajectory with states ``(26, 6)``."""
        states = np.asarray(trajectory.states, dtype=np.float64)
        if states.shape != (self.horizon + 1, 6):
            raise InputError(
                f"`trajectory.states` of domain 'lds' must have shape ({self.horizon + 1}, 6); "
                f"got {states.shape}."
            )
        post = states[1:]
        positions, velocities = post[:, 0::2], post[:, 1::2]
        mean_speed = np.abs(velocities).mean(axis=0, keepdims=True)
        mean_dist = np.abs(positions - TARGET_POSITION).mean(axis=0, keepdims=True)
        return _lds_features(mean_speed, mean_dist)[0]

    def batch_features(self, params: Any) -> np.ndarray:
        """Features of many parameter vectors, ``(n, 15)`` -> ``(n, 6)``, vectorized.

        The rollout runs for all trajectories at once, one step at a time, and
        accumulates the feature sums instead of storing the states.
        """
        params = self.check_params(params)
        out = np.empty((len(params), self.d))
        for start in range(0, len(params), _BLOCK):
            _, controls = self.split_params(params[start : start + _BLOCK])
            n = len(controls)
            positions, velocities = np.zeros((n, 3)), np.zeros((n, 3))
            sum_speed, sum_dist = np.zeros((n, 3)), np.zeros((n, 3))
            for t in range(self.horizon):
                positions = positions + POSITION_GAIN * velocities
                velocities = velocities + INPUT_GAIN * controls[:, t]
                sum_speed += np.abs(velocities)
                sum_dist += np.abs(positions - TARGET_POSITION)
            out[start : start + n] = _lds_features(
                sum_speed / self.horizon, sum_dist / self.horizon
            )
        return out

    # ----- picture ------------------------------------------------------------------------
    def render(
        self, trajectory: Trajectory, *, animate: bool = True, dpi: int = 80
    ) -> list[np.ndarray]:
        """Plots of the three positions and velocities over time, as RGB frames.

        Args:
            trajectory: a rollout of this domain.
            animate: one frame per state revealing the curves step by step
                (``26`` frames); ``False`` gives the single finished plot.
            dpi: resolution of the 6.4 x 4.8 inch figure.

        Returns:
            frames ``(H, W, 3)`` uint8, all of the same shape.
        """
        try:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure
        except ImportError:
            raise DependencyNotInstalled("matplotlib", "domains") from None

        states = np.asarray(trajectory.states, dtype=np.float64)
        steps = np.arange(len(states))
        figure = Figure(figsize=(6.4, 4.8), dpi=dpi)
        canvas = FigureCanvasAgg(figure)
        axes = figure.subplots(3, 1, sharex=True)
        lines = []
        for k, ax in enumerate(axes):
            p, v = states[:, 2 * k], states[:, 2 * k + 1]
            ax.axhline(TARGET_POSITION, color="0.6", linestyle="--", linewidth=1)
            lines.append(ax.plot([], [], color="tab:blue", label=f"p{k + 1}")[0])
            lines.append(ax.plot([], [], color="tab:orange", label=f"v{k + 1}")[0])
            low = min(p.min(), v.min(), TARGET_POSITION)
            high = max(p.max(), v.max(), TARGET_POSITION)
            margin = 0.1 * (high - low) + 1e-3
            ax.set_xlim(0, len(states) - 1)
            ax.set_ylim(low - margin, high + margin)
            ax.set_ylabel(f"system {k + 1}")
            ax.legend(loc="upper left", fontsize=8)
            ax.grid(alpha=0.3)
        axes[-1].set_xlabel("step")
        figure.tight_layout()

        # Draw the axes once, then only the growing curves on top (blitting).
        canvas.draw()
        background = canvas.copy_from_bbox(figure.bbox)
        frames = []
        ends = range(1, len(states) + 1) if animate else [len(states)]
        for end in ends:
            canvas.restore_region(background)
            for j, line in enumerate(lines):
                line.set_data(steps[:end], states[:end, j])
                line.axes.draw_artist(line)
            frames.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
        return frames
