r"""Driver with the feature map of the authors' demonstrations experiment (``features="paper"``).

The car model and the road are :mod:`dempref.domains.driver`'s. What differs is
what a trajectory is and how it is scored:

* **Features** are summed over states, not averaged, and not scaled:
  ``f1 = exp(-30 min_k (x - c_k)^2)``, ``f2 = -0.25 (v + 1)^2``,
  ``f3 = sin θ``, ``f4 = exp(-(14 (x - x_o)^2 + 6 (y - y_o)^2)) - 1``.
* **A query trajectory** lasts 10 steps and starts from a scenario that is part of
  its parameters: both cars' initial states and the other car's 10 controls. Its
  features sum the states ``s_0 .. s_9`` (the initial state included, so the
  last control moves nothing that is scored), as the authors' query generator did.
* **A demonstration** lasts 50 steps from the fixed start ``(0, -0.4, π/2, 0.4)``
  beside the other car at ``(0.17, 0, π/2, 0.4)``, which drives with zero
  controls (its speed shrinks by 0.9 each step); its features sum ``s_1 .. s_50``.
  :func:`mpc_demonstration` is the authors' planner that made them.

The functions below also give exact gradients of summed features through the
Euler dynamics (:func:`rollout_vjp`), used by the planner and by the authors'
query optimization (:mod:`dempref.queries.authors`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from dempref.domains.base import AuthorsDemo, Trajectory
from dempref.domains.driver import DT, FRICTION, LANE_CENTERS, Driver, euler_step
from dempref.errors import InputError
from dempref.util.seeding import RngLike

QUERY_HORIZON = 10  # steps of a query trajectory
DEMO_HORIZON = 50  # steps of a demonstration
ROBOT_DEMO_START = np.array([0.0, -0.4, np.pi / 2, 0.4])  # x, y, θ (rad), v
OTHER_DEMO_START = np.array([0.17, 0.0, np.pi / 2, 0.4])
# Bounds of a car's initial state in a query scenario: x, y, θ (rad), v.
STATE_LOW = np.array([-0.15, -0.1, 0.4 * np.pi, 0.0])
STATE_HIGH = np.array([0.15, 0.2, 0.6 * np.pi, 1.0])
N_SCENARIO = 4 + 4 + 2 * QUERY_HORIZON  # robot and other initial states, other controls

LANE_SHARPNESS = 30.0  # 1/units², the lane-centre bump
SPEED_GAIN = 0.25  # f2 = -0.25 (v + 1)^2
COLLISION_WEIGHTS = (14.0, 6.0)  # 1/units², across (x) and along (y) the road

# The authors' planner (model-predictive control) of the demonstrations.
MPC_HORIZON = 5  # steps planned ahead
MPC_CONTROL_COST = 0.01  # per unit of ‖u‖² per step
MPC_BARRIER = 100.0  # weight of the soft bound on the steering
MPC_BARRIER_WIDTH = 0.05  # e-folding width of that bound


# ----- features and their gradients -------------------------------------------------------
def paper_step_terms(robot: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Per-state feature terms ``(..., 4)`` of robot and other-car states ``(..., 4)``."""
    x, y, theta, v = np.moveaxis(robot, -1, 0)
    lane_gap = np.min((x[..., None] - LANE_CENTERS) ** 2, axis=-1)
    dx, dy = x - other[..., 0], y - other[..., 1]
    return np.stack(
        [
            np.exp(-LANE_SHARPNESS * lane_gap),
            -SPEED_GAIN * (v + 1.0) ** 2,
            np.sin(theta),
            np.exp(-(COLLISION_WEIGHTS[0] * dx**2 + COLLISION_WEIGHTS[1] * dy**2)) - 1.0,
        ],
        axis=-1,
    )


def paper_step_terms_vjp(
    robot: np.ndarray, other: np.ndarray, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Gradients of ``weights · paper_step_terms(robot, other)`` with respect to the
    robot's and the other car's states, each ``(..., 4)`` (``weights`` ``(..., 4)``)."""
    x, y, theta, v = np.moveaxis(robot, -1, 0)
    gaps = x[..., None] - LANE_CENTERS
    nearest = np.take_along_axis(gaps, np.argmin(gaps**2, axis=-1)[..., None], axis=-1)[..., 0]
    lane = np.exp(-LANE_SHARPNESS * nearest**2)
    dx, dy = x - other[..., 0], y - other[..., 1]
    bump = np.exp(-(COLLISION_WEIGHTS[0] * dx**2 + COLLISION_WEIGHTS[1] * dy**2))
    w1, w2, w3, w4 = np.moveaxis(weights, -1, 0)
    d_dx = -2 * COLLISION_WEIGHTS[0] * dx * bump * w4
    d_dy = -2 * COLLISION_WEIGHTS[1] * dy * bump * w4
    robot_grad = np.stack(
        [
            -2 * LANE_SHARPNESS * nearest * lane * w1 + d_dx,
            d_dy,
            np.cos(theta) * w3,
            -2 * SPEED_GAIN * (v + 1.0) * w2,
        ],
        axis=-1,
    )
    zeros = np.zeros_like(d_dx)
    return robot_grad, np.stack([-d_dx, -d_dy, zeros, zeros], axis=-1)


# ----- rollouts and their gradients ---------------------------------------------------------
def car_rollout(start: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """States ``(n, T + 1, 4)`` of cars from ``start`` ``(n, 4)`` under ``controls``
    ``(n, T, 2)``."""
    n, horizon = controls.shape[:2]
    states = np.empty((n, horizon + 1, 4))
    states[:, 0] = start
    for t in range(horizon):
        states[:, t + 1] = euler_step(states[:, t], controls[:, t])
    return states


def rollout_vjp(
    states: np.ndarray, controls: np.ndarray, state_grads: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Back-propagate ``state_grads`` ``(n, T + 1, 4)`` (the gradient of an objective with
    respect to each state of a rollout, taken as independent) through the Euler dynamics.

    Args:
        states: ``(n, T + 1, 4)`` from :func:`car_rollout`.
        controls: ``(n, T, 2)`` its controls.
        state_grads: ``(n, T + 1, 4)``.

    Returns:
        ``(d/d start (n, 4), d/d controls (n, T, 2))`` of the objective.
    """
    horizon = controls.shape[1]
    control_grads = np.empty(controls.shape)
    lam = state_grads[:, horizon].copy()
    for t in range(horizon - 1, -1, -1):
        _, _, theta, v = np.moveaxis(states[:, t], -1, 0)
        steer = controls[:, t, 0]
        lx, ly, lt, lv = np.moveaxis(lam, -1, 0)
        control_grads[:, t, 0] = lt * DT * v
        control_grads[:, t, 1] = lv * DT
        lam = state_grads[:, t] + np.stack(
            [
                lx,
                ly,
                lt + DT * v * (ly * np.cos(theta) - lx * np.sin(theta)),
                DT * (lx * np.cos(theta) + ly * np.sin(theta) + lt * steer)
                + lv * (1.0 - DT * FRICTION),
            ],
            axis=-1,
        )
    return lam, control_grads


def split_scenario(initial: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A query scenario ``(n, 28)`` as robot start ``(n, 4)``, other start ``(n, 4)`` and
    other controls ``(n, 10, 2)``."""
    initial = np.asarray(initial, dtype=np.float64)
    return initial[:, :4], initial[:, 4:8], initial[:, 8:].reshape(len(initial), QUERY_HORIZON, 2)


def demo_other_states(horizon: int = DEMO_HORIZON) -> np.ndarray:
    """The other car's states ``(horizon + 1, 4)`` during a demonstration (zero controls)."""
    return car_rollout(OTHER_DEMO_START[None], np.zeros((1, horizon, 2)))[0]


# ----- the authors' planner ---------------------------------------------------------------------
@dataclass(frozen=True)
class MPCResult:
    """A demonstration of :func:`mpc_demonstration`.

    Attributes:
        trajectory: the 50-step rollout (robot states ``(51, 4)``, controls ``(50, 2)``,
            ``extra["other_states"]`` ``(51, 4)``).
        features: ``(4,)`` its features, summed over ``s_1 .. s_50``.
        n_evaluations: objective evaluations of the planner (all steps).
    """

    trajectory: Trajectory
    features: np.ndarray
    n_evaluations: int


def _mpc_objective(
    controls: np.ndarray, state: np.ndarray, other: np.ndarray, weights: np.ndarray
) -> tuple[float, np.ndarray]:
    """Minus the planner's reward over its horizon and minus its gradient, of the flat
    plan ``controls`` ``(2 H,)`` from ``state`` ``(4,)`` beside the frozen ``other``."""
    plan = controls.reshape(1, MPC_HORIZON, 2)
    states = car_rollout(state[None], plan)
    reached = states[0, 1:]
    others = np.broadcast_to(other, reached.shape)
    reward = float(np.sum(paper_step_terms(reached, others) @ weights))
    steer = plan[0, :, 0]
    upper = np.exp((steer - 1.0) / MPC_BARRIER_WIDTH)
    lower = np.exp((-1.0 - steer) / MPC_BARRIER_WIDTH)
    reward -= MPC_CONTROL_COST * float(np.sum(plan**2))
    reward -= MPC_BARRIER * float(np.sum(upper + lower))
    grads = np.zeros((1, MPC_HORIZON + 1, 4))
    grads[0, 1:], _ = paper_step_terms_vjp(reached, others, np.broadcast_to(weights, (5, 4)))
    _, control_grads = rollout_vjp(states, plan, grads)
    control_grads -= 2 * MPC_CONTROL_COST * plan
    control_grads[0, :, 0] -= MPC_BARRIER * (upper - lower) / MPC_BARRIER_WIDTH
    return -reward, -control_grads.ravel()


def mpc_demonstration(weights: Any, horizon: int = DEMO_HORIZON) -> MPCResult:
    r"""The authors' model-predictive demonstration of a Driver under reward ``weights``.

    At each of ``horizon`` steps the planner maximizes, over its next 5 controls,

    .. math:: \sum_{k=1}^{5} \hat w \cdot f(\hat s_k, o_0) - 0.01 \lVert u_k \rVert^2
        - 100 \left(e^{(u_{k,1} - 1)/0.05} + e^{(-1 - u_{k,1})/0.05}\right)

    with :math:`\hat w = w / \lVert w \rVert`, :math:`\hat s_k` the predicted robot
    states and :math:`o_0` the other car's *initial* state, frozen in the plan. It
    uses SciPy's L-BFGS-B (default settings) with exact gradients within
    ``[-1, 1]`` per control, warm-started from the previous plan shifted by one step
    (a zero control appended; zeros at the start). The robot applies the first
    control; the other car applies zero controls. Deterministic: every call with
    the same weights gives the same demonstration.

    Args:
        weights: ``(4,)`` reward weights of the paper feature map (any norm, not 0).
        horizon: steps of the demonstration (50 as the authors').

    Returns:
        An :class:`MPCResult`.
    """
    from scipy.optimize import minimize

    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (4,) or not np.all(np.isfinite(w)) or not np.any(w):
        raise InputError(f"`weights` must be 4 finite numbers, not all 0; got {weights!r}.")
    w = w / np.linalg.norm(w)
    robot = np.empty((horizon + 1, 4))
    robot[0] = ROBOT_DEMO_START
    other = demo_other_states(horizon)
    applied = np.empty((horizon, 2))
    plan = np.zeros(2 * MPC_HORIZON)
    bounds = [(-1.0, 1.0)] * (2 * MPC_HORIZON)
    n_evaluations = 0
    for t in range(horizon):
        result = minimize(
            _mpc_objective,
            plan,
            args=(robot[t], OTHER_DEMO_START, w),
            jac=True,
            method="L-BFGS-B",
            bounds=bounds,
        )
        n_evaluations += int(result.nfev)
        chosen = np.clip(result.x, -1.0, 1.0).reshape(MPC_HORIZON, 2)
        applied[t] = chosen[0]
        robot[t + 1] = euler_step(robot[t], applied[t])
        plan = np.concatenate([chosen[1:], np.zeros((1, 2))]).ravel()
    trajectory = Trajectory(
        states=robot, controls=applied, extra={"other_states": other, "kind": "demonstration"}
    )
    features = paper_step_terms(robot[1:], other[1:]).sum(axis=0)
    return MPCResult(trajectory, features, n_evaluations)


class PaperDriver(Driver):
    r"""Driver with the authors' summed features, query scenarios and demonstrations.

    ## Description
    The car model of :class:`~dempref.domains.driver.Driver` (Euler steps of 0.1 s,
    friction 1, three lanes of width 0.17). A *query trajectory* lasts ``T = 10``
    steps from a scenario that is part of its parameters; a *demonstration* lasts 50
    steps from the fixed start ``(0, -0.4, π/2, 0.4)`` beside the other car at
    ``(0.17, 0, π/2, 0.4)``, which applies zero controls (so its speed shrinks by
    a factor 0.9 per step) — the authors' demonstration scene.

    ## Parameters
    48 values, the scenario first:

    * 8 initial-state values: the robot's ``(x, y, θ, v)``, then the other car's,
      each within ``x ∈ [-0.15, 0.15]``, ``y ∈ [-0.1, 0.2]``,
      ``θ ∈ [0.4π, 0.6π]``, ``v ∈ [0, 1]``;
    * 20 values: the other car's ``(steer, acc)`` at steps 0..9, in ``[-1, 1]``;
    * 20 values: the robot's ``(steer, acc)`` at steps 0..9 (10 chunks of one step).

    The first 28 values are :attr:`~dempref.domains.base.Domain.initial_low` ..
    ``initial_high``. The authors' queries share the scenario between their two
    options and differ in the robot's controls only (68 free values per query,
    :class:`dempref.queries.authors.AuthorsDriverQueries`); a random query set draws every
    trajectory's 48 values independently, scenario included.

    ## Features
    ``d = 4``, summed (not averaged, not scaled) over the scored states, with
    ``(x_o, y_o)`` the other car at the same step: ``lane = Σ exp(-30 min_k
    (x - c_k)²)``, ``speed = Σ -0.25 (v + 1)²``, ``heading = Σ sin θ``,
    ``collision = Σ (exp(-(14 Δx² + 6 Δy²)) - 1)``. A 10-step trajectory scores
    ``s_0 .. s_9`` (its last control moves nothing scored); a 50-step
    demonstration scores ``s_1 .. s_50``. Both are the authors' conventions.

    ## Version
    * v1: the feature map of the authors' demonstrations experiment.
    """

    feature_map = "paper"
    horizon = QUERY_HORIZON
    n_chunks = QUERY_HORIZON
    initial_low = np.concatenate([STATE_LOW, STATE_LOW, np.full(2 * QUERY_HORIZON, -1.0)])
    initial_high = np.concatenate([STATE_HIGH, STATE_HIGH, np.full(2 * QUERY_HORIZON, 1.0)])
    teleoperation = None  # the browser replicates the default scene only
    phrases = {
        **Driver.phrases,
        "speed": ("drives slower", "drives faster"),  # -0.25 (v + 1)^2 falls as v grows
    }
    authors_queries = "optimized"
    authors_demos = "copies"
    authors_demo_note = (
        "Driver: the authors' model-predictive planner (5-step horizon, the other car "
        "frozen at its start in the plan) under the true weights; it is deterministic, "
        "so L demonstrations are L identical copies of one."
    )

    def __init__(self) -> None:
        self._other_states = demo_other_states()
        self._other_states.setflags(write=False)

    @property
    def other_states(self) -> np.ndarray:
        """The other car's states ``(51, 4)`` of a demonstration (read-only)."""
        return self._other_states

    # ----- dynamics ----------------------------------------------------------------------------
    def rollout_controls(
        self, controls: np.ndarray, *, initial: np.ndarray | None = None
    ) -> Trajectory:
        """Roll out a query trajectory or a demonstration.

        Args:
            controls: ``(10, 2)`` robot controls of a query trajectory (with ``initial``),
                or ``(50, 2)`` of a demonstration (without).
            initial: the scenario ``(28,)`` of a query trajectory.

        Returns:
            robot states ``(T + 1, 4)``, ``extra["other_states"]`` ``(T + 1, 4)`` and
            ``extra["kind"]`` (``"query"`` or ``"demonstration"``).
        """
        controls = np.asarray(controls, dtype=np.float64)
        if initial is None or np.size(initial) == 0:
            if controls.shape != (DEMO_HORIZON, 2):
                raise InputError(
                    f"a demonstration of domain 'driver@paper' has controls of shape "
                    f"({DEMO_HORIZON}, 2); got {controls.shape}. A {QUERY_HORIZON}-step query "
                    f"trajectory also needs `initial`, its 28 scenario values."
                )
            if np.any(np.abs(controls) > 1.0 + 1e-9) or not np.all(np.isfinite(controls)):
                raise InputError("`controls` of domain 'driver@paper' must lie within [-1, 1].")
            controls = np.clip(controls, -1.0, 1.0)
            robot = car_rollout(ROBOT_DEMO_START[None], controls[None])[0]
            extra = {"other_states": self._other_states.copy(), "kind": "demonstration"}
            return Trajectory(states=robot, controls=controls, extra=extra)
        controls = self.check_controls(controls)
        scenario = np.asarray(initial, dtype=np.float64).reshape(1, -1)
        params = self.check_params(np.concatenate([scenario[0], controls.ravel()]))
        robot_start, other_start, other_controls = split_scenario(params[:, :N_SCENARIO])
        robot = car_rollout(robot_start, controls[None])[0]
        other = car_rollout(other_start, other_controls)[0]
        extra = {"other_states": other, "other_controls": other_controls[0], "kind": "query"}
        return Trajectory(states=robot, controls=controls, extra=extra)

    # ----- features --------------------------------------------------------------------------
    def trajectory_features(self, trajectory: Trajectory) -> np.ndarray:
        """Features ``(4,)``: sums over ``s_0..s_9`` of a query trajectory (11 states) or
        over ``s_1..s_50`` of a demonstration (51 states)."""
        robot = np.asarray(trajectory.states, dtype=np.float64)
        other = np.asarray(trajectory.extra.get("other_states", ()), dtype=np.float64)
        if robot.ndim != 2 or robot.shape[1] != 4 or other.shape != robot.shape:
            raise InputError(
                "`trajectory` of domain 'driver@paper' needs robot states (T + 1, 4) and "
                f"extra['other_states'] of the same shape; got {robot.shape} and {other.shape}."
            )
        if len(robot) == QUERY_HORIZON + 1:
            scored = slice(0, QUERY_HORIZON)
        elif len(robot) == DEMO_HORIZON + 1:
            scored = slice(1, DEMO_HORIZON + 1)
        else:
            raise InputError(
                f"`trajectory` of domain 'driver@paper' must have {QUERY_HORIZON + 1} states "
                f"(a query) or {DEMO_HORIZON + 1} (a demonstration); got {len(robot)}."
            )
        return paper_step_terms(robot[scored], other[scored]).sum(axis=0)

    def batch_features(self, params: Any) -> np.ndarray:
        """Features of many query trajectories, ``(n, 48)`` -> ``(n, 4)``, vectorized."""
        params = self.check_params(params)
        initial, controls = self.split_params(params)
        robot_start, other_start, other_controls = split_scenario(initial)
        robot = car_rollout(robot_start, controls)
        other = car_rollout(other_start, other_controls)
        scored = slice(0, QUERY_HORIZON)
        return paper_step_terms(robot[:, scored], other[:, scored]).sum(axis=1)

    def demonstration_features(self, controls: Any) -> np.ndarray:
        """Features ``(4,)`` of a 50-step demonstration with robot controls ``(50, 2)``."""
        return self.trajectory_features(self.rollout_controls(controls))

    def authors_demonstration(self, weights: Any, *, rng: RngLike = None) -> AuthorsDemo:
        """The authors' planner's demonstration (:func:`mpc_demonstration`); ``rng`` is
        unused: the planner is deterministic."""
        result = mpc_demonstration(weights)
        return AuthorsDemo(result.features, result.trajectory)
