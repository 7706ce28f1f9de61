"""Driver: a robot car on a three-lane highway next to a car that merges into its lane."""

from __future__ import annotations

from typing import Any

import numpy as np

from dempref.domains.base import Domain, Notable, Presentation, Reading, Trajectory
from dempref.errors import DependencyNotInstalled, InputError

# Car model (x, y, θ, v): unicycle with friction, explicit Euler.
DT = 0.1  # s per control step
FRICTION = 1.0  # 1/s, v relaxes towards the acceleration command

# Road: along +y, in road units (a lane is 0.17 wide).
LANE_WIDTH = 0.17  # road units
LANE_CENTERS = np.array([-0.17, 0.0, 0.17])  # x of the three lane centres
FENCE_X = 0.34  # the fences stand at x = ±0.34

ROBOT_START = np.array([0.0, -0.3, np.pi / 2, 0.4])  # x, y, θ (rad), v (units/s)
OTHER_START = np.array([0.17, 0.0, np.pi / 2, 0.41])
OTHER_SPEED = 0.41  # units/s, the other car's cruising speed (acc command)

# Normalizing constants of the four features (the authors' values).
LANE_SCALE = 0.15343634
SPEED_SCALE = 0.42202643
HEADING_SCALE = 0.06112367
COLLISION_SCALE = 0.15258019
FEATURE_SCALE = np.array([LANE_SCALE, SPEED_SCALE, HEADING_SCALE, COLLISION_SCALE])
LANE_SHARPNESS = 30.0  # 1/units², width of the lane-centre bump
TARGET_SPEED = 1.0  # units/s
COLLISION_WEIGHTS = (7.0, 3.0)  # 1/units², across (x) and along (y) the road

# Drawing only (no effect on the dynamics or the features).
CAR_LENGTH = 0.12  # road units
CAR_WIDTH = 0.07  # road units
CAMERA_MARGIN = 0.1  # road units kept in view beyond the fences and around the robot

# Trajectories per block in `batch_features`, so that memory stays bounded.
_BLOCK = 65_536


# ----- the features read as quantities (Domain.readings) ------------------------------------
# Each feature is a mean over the 50 states; its reading is the steady value that gives it.
def _lane_distance(feature: np.ndarray) -> np.ndarray:
    """``lane`` -> distance from the nearest lane centre, in lane widths."""
    bump = np.clip(np.asarray(feature) * LANE_SCALE, 1e-12, 1.0)
    return np.sqrt(-np.log(bump) / LANE_SHARPNESS) / LANE_WIDTH


def _speed_share(feature: np.ndarray) -> np.ndarray:
    """``speed`` -> speed in % of the target speed (the car never exceeds it: acc <= 1)."""
    return 100.0 * (1.0 - np.sqrt(np.maximum(np.asarray(feature) * SPEED_SCALE, 0.0)))


def _heading_angle(feature: np.ndarray) -> np.ndarray:
    """``heading`` -> angle between the car and the road's direction, in degrees."""
    return np.degrees(np.arccos(np.clip(np.asarray(feature) * HEADING_SCALE, -1.0, 1.0)))


def _gap(feature: np.ndarray) -> np.ndarray:
    """``collision`` -> distance to the other car along the road, in car lengths."""
    closeness = np.clip(np.asarray(feature) * COLLISION_SCALE, 1e-12, 1.0)
    return np.sqrt(-np.log(closeness) / COLLISION_WEIGHTS[1]) / CAR_LENGTH


def euler_step(states: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """One Euler step of the car model.

    Args:
        states: ``(..., 4)`` car states ``(x, y, θ, v)``.
        controls: ``(..., 2)`` ``(steer, acc)``, broadcast against ``states``.

    Returns:
        the next states, ``(..., 4)``.
    """
    x, y, theta, v = np.moveaxis(states, -1, 0)
    steer, acc = np.moveaxis(controls, -1, 0)
    return np.stack(
        [
            x + DT * v * np.cos(theta),
            y + DT * v * np.sin(theta),
            theta + DT * v * steer,
            v + DT * (acc - FRICTION * v),
        ],
        axis=-1,
    )


def camera(x: float, half_view: float) -> tuple[float, float]:
    """Where the top view looks sideways, and how far it zooms out, for the robot at ``x``.

    The road stays centred while the robot is within half the view's half-width
    (``half_view``, road units) of the centre; beyond, the view follows it. The road
    (fences included) and the robot always stay in view: when both do not fit, the view
    zooms out to hold them. ``driver.js`` draws with the same camera.

    Returns:
        ``(x_centre, zoom)``: the view's centre in road units and the factor (at most 1)
        of the zoom.
    """
    free = 0.5 * half_view
    follow = min(max(0.0, x - free), x + free)
    low = min(-FENCE_X - CAMERA_MARGIN, x - CAMERA_MARGIN)
    high = max(FENCE_X + CAMERA_MARGIN, x + CAMERA_MARGIN)
    if high - low <= 2 * half_view:
        return min(max(follow, high - half_view), low + half_view), 1.0
    return (low + high) / 2, 2 * half_view / (high - low)


def other_car_plan(horizon: int = 50) -> np.ndarray:
    """The other car's fixed controls ``(horizon, 2)``: it merges left and speeds up."""
    plan = np.zeros((horizon, 2))
    plan[:, 1] = OTHER_SPEED
    plan[10:20, 0] = 1.0  # steer left into the robot's lane ...
    plan[20:30, 0] = -1.0  # ... and straighten out
    plan[30:, 1] = 1.3 * OTHER_SPEED  # then speed up
    return plan


def step_terms(robot: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Unscaled per-step feature terms ``(..., 4)`` of robot and other-car states ``(..., 4)``."""
    x, y, theta, v = np.moveaxis(robot, -1, 0)
    lane_gap = np.min((x[..., None] - LANE_CENTERS) ** 2, axis=-1)
    dx, dy = x - other[..., 0], y - other[..., 1]
    return np.stack(
        [
            np.exp(-LANE_SHARPNESS * lane_gap),
            (v - TARGET_SPEED) ** 2,
            np.sin(theta),
            np.exp(-(COLLISION_WEIGHTS[0] * dx**2 + COLLISION_WEIGHTS[1] * dy**2)),
        ],
        axis=-1,
    )


class Driver(Domain):
    r"""A robot car on a three-lane highway with one other car that cuts in.

    ## Description
    Cars follow ``(x, y, θ, v)`` with explicit Euler steps of ``dt = 0.1 s``
    and friction 1:

    $$x \mathrel{+}= dt\,v\cos\theta,\; y \mathrel{+}= dt\,v\sin\theta,\;
    \theta \mathrel{+}= dt\,v\,\mathrm{steer},\; v \mathrel{+}= dt\,(acc - v).$$

    The road runs along ``y`` with three lanes of width 0.17 centred at
    ``x = -0.17, 0, 0.17`` and fences at ``x = ±0.34``. The robot starts at
    ``(0, -0.3, π/2, 0.4)``; the other car starts at ``(0.17, 0, π/2, 0.41)``
    and follows a fixed plan (steps 0-9 straight, 10-19 steer +1, 20-29 steer
    -1, 30-49 speed up to 1.3·0.41): it merges into the robot's lane. Its
    states are in ``Trajectory.extra["other_states"]``. ``T = 50`` steps (5 s).

    ## Parameters
    10 values: 5 chunks of ``(steer, acc)``, each in ``[-1, 1]`` and held for
    10 steps.

    ## Features
    ``d = 4``, means over the 50 post-step states:
    ``lane = mean exp(-30·min_k (x - c_k)²) / 0.15343634``,
    ``speed = mean (v - 1)² / 0.42202643``,
    ``heading = mean sin θ / 0.06112367``,
    ``collision = mean exp(-(7 Δx² + 3 Δy²)) / 0.15258019`` (robot minus other car).

    ## Version
    * v1: the DemPref paper's Driver.
    """

    name = "driver"
    title = "Driver: a car on a highway"
    presentation = Presentation(
        drawer="road",  # static/app.js draws the road and both cars from the states
        drawn_size=(280, 350),
        # the app's tuned epsilons (dempref.app.facts.default_costs says how they were tuned)
        default_cost={"linear": 0.2725, "gp": 0.2665},
    )
    feature_names = ("lane", "speed", "heading", "collision")
    horizon = 50
    dt = DT
    n_chunks = 5
    control_low = np.array([-1.0, -1.0])  # steer (rad per unit of distance), acc (units/s²)
    control_high = np.array([1.0, 1.0])
    teleoperation = "browser"  # the page replicates these dynamics (dempref/app/static/driver.js)
    speed = "fast"  # features vectorized over trajectories
    phrases = {
        "lane": ("keeps closer to the lane centre", "strays further from the lane centre"),
        "speed": (
            "drives slower (further from the target speed)",
            "keeps closer to the target speed",
        ),
        "heading": (
            "points more straight along the road",
            "turns further away from the road's direction",
        ),
        "collision": ("comes closer to the other car", "keeps further from the other car"),
    }
    display_names = {
        "lane": "keeping to a lane centre",
        "speed": "distance from the target speed",  # larger: slower (acc <= 1)
        "heading": "heading along the road",
        "collision": "closeness to the other car",
    }
    readings = {
        "lane": Reading("distance from a lane centre", "lane widths", _lane_distance),
        "speed": Reading("speed", "% of the target speed", _speed_share),
        "heading": Reading("angle to the road", "°", _heading_angle),
        "collision": Reading("distance to the other car", "car lengths", _gap),
    }
    reference_weights = (0.5, -0.2, 0.2, -0.7)  # the paper's demonstration runs

    def __init__(self) -> None:
        plan = other_car_plan(self.horizon)
        other = np.empty((self.horizon + 1, 4))
        other[0] = OTHER_START
        for t in range(self.horizon):
            other[t + 1] = euler_step(other[t], plan[t])
        self._other_states = other
        self._other_states.setflags(write=False)

    @property
    def other_states(self) -> np.ndarray:
        """The other car's states ``(51, 4)``, the same for every trajectory (read-only)."""
        return self._other_states

    # ----- dynamics -------------------------------------------------------------------
    def rollout_controls(
        self, controls: np.ndarray, *, initial: np.ndarray | None = None
    ) -> Trajectory:
        """Roll out ``controls`` ``(50, 2)`` of (steer, acc) into robot states ``(51, 4)``."""
        if initial is not None and np.size(initial) > 0:
            raise InputError(
                f"domain 'driver' has no initial-state parameters; got `initial` of size "
                f"{np.size(initial)}. Pass only `controls`."
            )
        controls = self.check_controls(controls)
        states = np.empty((self.horizon + 1, 4))
        states[0] = ROBOT_START
        for t in range(self.horizon):
            states[t + 1] = euler_step(states[t], controls[t])
        return Trajectory(
            states=states, controls=controls, extra={"other_states": self._other_states.copy()}
        )

    # ----- features ---------------------------------------------------------------------
    def trajectory_features(self, trajectory: Trajectory) -> np.ndarray:
        """Features ``(4,)`` of a trajectory with robot states ``(51, 4)``."""
        states = np.asarray(trajectory.states, dtype=np.float64)
        if states.shape != (self.horizon + 1, 4):
            raise InputError(
                f"`trajectory.states` of domain 'driver' must have shape ({self.horizon + 1}, 4); "
                f"got {states.shape}."
            )
        terms = step_terms(states[1:], self._other_states[1:])
        return terms.mean(axis=0) / FEATURE_SCALE

    def batch_features(self, params: Any) -> np.ndarray:
        """Features of many parameter vectors, ``(n, 10)`` -> ``(n, 4)``, vectorized.

        All cars advance together one step at a time; the feature sums are
        accumulated instead of storing the states.
        """
        params = self.check_params(params)
        out = np.empty((len(params), self.d))
        for start in range(0, len(params), _BLOCK):
            _, controls = self.split_params(params[start : start + _BLOCK])
            n = len(controls)
            states = np.broadcast_to(ROBOT_START, (n, 4))
            sums = np.zeros((n, self.d))
            for t in range(self.horizon):
                states = euler_step(states, controls[:, t])
                sums += step_terms(states, self._other_states[t + 1])
            out[start : start + n] = sums / self.horizon / FEATURE_SCALE
        return out

    def notable(self, trajectory: Trajectory) -> list[Notable]:
        """A crash into the other car (the bodies overlap), leaving the road (the car's
        centre beyond the road's edge) and turning round (facing backwards), each at its
        first time, in the order they happen."""
        states = np.asarray(trajectory.states, dtype=np.float64)
        other = np.asarray(trajectory.extra.get("other_states", self._other_states))
        n = min(len(states), len(other))
        dx = np.abs(states[:n, 0] - other[:n, 0])
        dy = np.abs(states[:n, 1] - other[:n, 1])
        events = {
            ("crash", "crashes into the yellow car"): (dx < CAR_WIDTH) & (dy < CAR_LENGTH),
            ("off_road", "leaves the road"): np.abs(states[:, 0]) > 1.5 * LANE_WIDTH,
            ("turns_round", "turns round to face backwards"): np.sin(states[:, 2]) < 0,
        }
        found = [
            Notable(kind, phrase, float(np.argmax(when)) * self.dt)
            for (kind, phrase), when in events.items()
            if when.any()
        ]
        return sorted(found, key=lambda event: event.time)

    # ----- picture ------------------------------------------------------------------------
    def render(
        self,
        trajectory: Trajectory,
        *,
        width: int = 400,
        height: int = 500,
        pixels_per_unit: float = 400.0,
    ) -> list[np.ndarray]:
        """Top view of the road and both cars, one frame per state, camera following the robot.

        The camera follows the robot along the road, showing more road ahead of
        it than behind; sideways it keeps the road centred while the robot is
        within half the view's half-width of the centre, and follows it beyond,
        so a car that leaves the road stays in sight.

        Args:
            trajectory: a rollout of this domain (``extra["other_states"]`` is
                used when present).
            width, height: frame size in pixels.
            pixels_per_unit: zoom (a lane is ``0.17 * pixels_per_unit`` pixels wide).

        Returns:
            ``len(trajectory.states)`` frames ``(height, width, 3)`` uint8.
        """
        try:
            from PIL import Image, ImageDraw
        except ImportError:
            raise DependencyNotInstalled("pillow", "domains") from None

        robot = np.asarray(trajectory.states, dtype=np.float64)
        other = np.asarray(trajectory.extra.get("other_states", self._other_states))
        half_road = 1.5 * LANE_WIDTH
        frames = []
        for t in range(len(robot)):
            x_centre, zoom = camera(float(robot[t, 0]), width / 2 / float(pixels_per_unit))
            scale = float(pixels_per_unit) * zoom
            # The robot sits 30 % below the image centre: more road ahead.
            y_centre = robot[t, 1] + 0.3 * height / 2 / scale

            def px(
                x: float,
                y: float,
                y_centre: float = y_centre,
                x_centre: float = x_centre,
                scale: float = scale,
            ) -> tuple[float, float]:
                return width / 2 + (x - x_centre) * scale, height / 2 - (y - y_centre) * scale

            image = Image.new("RGB", (width, height), (86, 140, 70))
            draw = ImageDraw.Draw(image)
            y_top = y_centre + height / 2 / scale
            y_bottom = y_centre - height / 2 / scale
            draw.rectangle([px(-half_road, y_top), px(half_road, y_bottom)], fill=(90, 90, 95))
            for x_edge in (-half_road, half_road):
                draw.line([px(x_edge, y_top), px(x_edge, y_bottom)], fill=(235, 235, 235), width=3)
            dash = 0.1  # road units per dash period
            for k in range(int(np.floor(y_bottom / dash)), int(np.ceil(y_top / dash)) + 1):
                for x_line in (-LANE_WIDTH / 2, LANE_WIDTH / 2):
                    draw.line(
                        [px(x_line, k * dash), px(x_line, k * dash + dash / 2)],
                        fill=(235, 235, 235),
                        width=2,
                    )
            for x_fence in (-FENCE_X, FENCE_X):
                draw.line([px(x_fence, y_top), px(x_fence, y_bottom)], fill=(120, 90, 60), width=6)
            if t < len(other):
                self._draw_car(draw, px, other[t], body=(240, 200, 40))
            self._draw_car(draw, px, robot[t], body=(210, 40, 40))
            draw.text((8, 8), f"t = {t * self.dt:.1f} s", fill=(255, 255, 255))
            frames.append(np.asarray(image))
        return frames

    @staticmethod
    def _draw_car(draw: Any, px: Any, state: np.ndarray, *, body: tuple[int, int, int]) -> None:
        """Draw one car as a rectangle rotated to its heading, windshield at the front."""
        x, y, theta = state[0], state[1], state[2]
        forward = np.array([np.cos(theta), np.sin(theta)])
        left = np.array([-forward[1], forward[0]])
        centre = np.array([x, y])

        def corners(front: float, back: float, half_width: float) -> list[tuple[float, float]]:
            points = [
                centre + front * forward + half_width * left,
                centre + front * forward - half_width * left,
                centre + back * forward - half_width * left,
                centre + back * forward + half_width * left,
            ]
            return [px(float(p[0]), float(p[1])) for p in points]

        draw.polygon(
            corners(CAR_LENGTH / 2, -CAR_LENGTH / 2, CAR_WIDTH / 2), fill=body, outline=(20, 20, 20)
        )
        draw.polygon(
            corners(0.3 * CAR_LENGTH, 0.1 * CAR_LENGTH, 0.4 * CAR_WIDTH), fill=(40, 50, 70)
        )
