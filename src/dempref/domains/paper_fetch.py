"""Fetch with the arm, actions and feature map of the authors' demonstrations experiment
(``features="paper"``)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from dempref.domains._mujoco import OffscreenRenderer, mujoco
from dempref.domains.base import AuthorsDemo, Trajectory
from dempref.domains.fetch import (
    ACTION_SCALE,
    BASE_QPOS,
    N_SUBSTEPS,
    TRAIN_SCENE,
    Fetch,
    FetchStepper,
    build_model,
    fetch_raw_features,
)
from dempref.errors import InputError
from dempref.util._checks import as_float_array, check_positive_int

# The authors' start: base placed as Gymnasium's, torso lifted, arm joints set (rad).
TORSO_LIFT = 0.38  # m, robot0:torso_lift_joint
ARM_JOINTS = (
    "robot0:shoulder_pan_joint",
    "robot0:shoulder_lift_joint",
    "robot0:upperarm_roll_joint",
    "robot0:elbow_flex_joint",
    "robot0:forearm_roll_joint",
    "robot0:wrist_flex_joint",
    "robot0:wrist_roll_joint",
)
ARM_START = (1.364, -0.294, -2.948, 0.906, -0.275, -1.206, 3.086)  # rad
QUATERNION_BOUND = np.pi  # the authors' parameter bounds of the 4 quaternion entries
# The demonstration of the authors' runs, known only by its features (a recorded
# trajectory file of their repository): goal, table, obstacle.
AUTHORS_DEMO_FEATURES = (-4.944, -1.041, 32.370)
# The weights and restarts under which the authors' generator made that demonstration.
GENERATOR_WEIGHTS = (-0.3, -0.3, 0.9)
GENERATOR_RESTARTS = 10


class PaperFetchStepper(FetchStepper):
    """The control step of the authors' Fetch: a 7-D action ``a``, clipped to ``[-1, 1]``,
    moves the mocap target to the gripper body's pose plus ``(0.05 a[0:3], a[3:7])``
    (position, then the quaternion's entries added; MuJoCo normalizes it), then
    ``n_substeps`` physics steps; the blocked fingers are reset to 0."""

    def start_state(self) -> tuple[float, np.ndarray, np.ndarray]:
        """The authors' start, at rest: base placed, torso lifted, arm joints set."""
        data = mujoco.MjData(self.model)
        for name, value in BASE_QPOS.items():
            data.qpos[self.model.joint(name).qposadr[0]] = value
        data.qpos[self.model.joint("robot0:torso_lift_joint").qposadr[0]] = TORSO_LIFT
        for name, value in zip(ARM_JOINTS, ARM_START, strict=True):
            data.qpos[self.model.joint(name).qposadr[0]] = value
        mujoco.mj_forward(self.model, data)
        return float(data.time), data.qpos.copy(), data.qvel.copy()

    def run(
        self, data: mujoco.MjData, actions: np.ndarray, states: np.ndarray | None = None
    ) -> np.ndarray:
        """Apply 7-D ``actions`` ``(T, 7)``; gripper positions ``(T + 1, 3)`` (and, with
        ``states``, ``qpos, qvel`` written into it) as :meth:`FetchStepper.run`."""
        model, n_substeps = self.model, self.n_substeps
        mocap_pos, mocap_quat = data.mocap_pos[0], data.mocap_quat[0]
        gripper_pos, gripper_quat = data.xpos[self._gripper], data.xquat[self._gripper]
        grip_site, qpos, qvel = data.site_xpos[self._grip], data.qpos, data.qvel
        clipped = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
        offsets, rotations = ACTION_SCALE * clipped[:, :3], clipped[:, 3:]
        grip = np.empty((len(actions) + 1, 3))
        grip[0] = grip_site
        if states is not None:
            states[0, : model.nq], states[0, model.nq :] = qpos, qvel
        for index in range(1, len(actions) + 1):
            np.add(gripper_pos, offsets[index - 1], out=mocap_pos)
            np.add(gripper_quat, rotations[index - 1], out=mocap_quat)
            mujoco.mj_step(model, data, n_substeps)
            qpos[self._fingers] = 0.0
            mujoco.mj_kinematics(model, data)
            grip[index] = grip_site
            if states is not None:
                states[index, : model.nq], states[index, model.nq :] = qpos, qvel
        return grip


def build_paper_model() -> mujoco.MjModel:
    """:func:`~dempref.domains.fetch.build_model` of the training scene with the
    obstacle solid, as in the authors' scene (ours is visual only)."""
    model = build_model(TRAIN_SCENE)
    obstacle = model.geom("obstacle").id
    model.geom_contype[obstacle] = 1
    model.geom_conaffinity[obstacle] = 1
    return model


class PaperFetch(Fetch):
    r"""Fetch as the authors ran it: their start pose, 7-D actions, unscaled features.

    ## Description
    Our Fetch model (Gymnasium-Robotics' ``reach.xml``, 2 ms physics step, 5 steps
    per control step: 0.01 s, as the authors' 0.5 ms x 20), with the authors' scene:
    table at (1.5, 0.75, 0.1) m, a *solid* box obstacle at (1.55, 0.9, 0.53) m,
    goal at (1.4, 0.5, 0.4) m. The arm starts at rest with the base placed as
    Gymnasium's, the torso lifted to 0.38 m and the seven arm joints at
    ``(1.364, -0.294, -2.948, 0.906, -0.275, -1.206, 3.086)`` rad: the gripper then
    sits at about (1.02, 1.59, 1.55) m, high above and beside the table.

    Each control step with action ``a`` (7-D, clipped to ``[-1, 1]``) puts the mocap
    target on the gripper body moved by ``0.05 a[0:3]`` m with ``a[3:7]`` added to its
    orientation quaternion (so the gripper turns; ours keeps it fixed), then steps the
    physics. ``T = 150``.

    What cannot be reproduced: the authors simulated gym 0.10's FetchReach on MuJoCo
    1.5/2.0 (mujoco-py) with their own copy of the robot's MJCF; the solver, the
    contacts, the start velocities (theirs came from Gymnasium's start move, ours are
    zero) and the goal's 2 cm box on the table (ours is a marker that does not
    collide) differ, so the same actions do not give the same states.

    ## Parameters
    35 values: 5 chunks of a 7-D action, each held 30 steps: ``(dx, dy, dz)`` in
    ``[-1, 1]``, then 4 quaternion entries in ``[-π, π]`` (the authors' bounds; the
    environment clips them to ``[-1, 1]``, so a uniformly random entry is ±1 about
    two thirds of the time).

    ## Features
    ``d = 3``, unscaled means over the 151 gripper positions ``g`` (see
    :func:`~dempref.domains.fetch.fetch_raw_features`): goal
    ``-25 exp(-‖g - goal‖)``, table ``-5 exp(-|g_z - 0.1|)``, obstacle
    ``40 (1 - exp(-‖g - obstacle‖))``.

    ## Version
    * v1: the feature map of the authors' demonstrations experiment.

    Args:
        n_threads: threads simulating trajectories in :meth:`batch_features`.
    """

    feature_map = "paper"
    control_low = np.array([-1.0, -1.0, -1.0, *([-QUATERNION_BOUND] * 4)])
    control_high = -control_low
    teleoperation = None  # the app's keys drive 3-D position actions only
    authors_queries = "random"
    authors_demos = "single"
    authors_demo_note = (
        "Fetch: the authors' demonstration is a recorded trajectory that is not available "
        "as a trajectory here; it enters by its features, Phi_D = (-4.944, -1.041, 32.370). "
        "Their runs with 3 demonstrations used that one demonstration, so it is given once "
        "whatever L."
    )

    def __init__(self, *, n_threads: int = 2) -> None:
        self.n_threads = check_positive_int("n_threads", n_threads)
        self.model = build_paper_model()
        self.stepper = PaperFetchStepper(self.model, N_SUBSTEPS)
        self.start = self.stepper.start_state()
        self._datas = [mujoco.MjData(self.model) for _ in range(self.n_threads)]
        self._executor: ThreadPoolExecutor | None = None
        self._render_data = mujoco.MjData(self.model)
        self._renderer = OffscreenRenderer(self.model)

    def authors_demonstration(self, weights: Any, *, rng: Any = None) -> AuthorsDemo:
        """The authors' recorded demonstration, by its features only (the same whatever
        ``weights``: it was recorded once, under their own weights)."""
        return AuthorsDemo(np.array(AUTHORS_DEMO_FEATURES))

    def generated_demonstration(
        self,
        weights: Any = GENERATOR_WEIGHTS,
        *,
        n_restarts: int = GENERATOR_RESTARTS,
        maxfun: int = 1_000,
        rng: Any = None,
    ) -> AuthorsDemo:
        """A trajectory to show in place of the recorded one: the search the authors'
        generator ran to make it (:func:`dempref.domains.trajopt.restarted_lbfgsb` under
        ``(-0.3, -0.3, 0.9)``, 10 restarts; 5 to 20 minutes here). Its features are
        not the recorded demonstration's, because the simulators differ."""
        from dempref.domains.trajopt import restarted_lbfgsb

        found = restarted_lbfgsb(self, weights, n_restarts=n_restarts, maxfun=maxfun, rng=rng)
        return AuthorsDemo(found.features, self.rollout(found.params))

    def features_from_gripper(self, grip: np.ndarray) -> np.ndarray:
        """Unscaled features ``(..., 3)`` of gripper positions ``(..., n_states, 3)``."""
        return fetch_raw_features(grip, self.scene)

    def rollout_controls(
        self, controls: np.ndarray, *, initial: np.ndarray | None = None
    ) -> Trajectory:
        """Roll out one 7-D action per control step, ``controls`` ``(150, 7)``; states
        ``(151, 33)`` as :meth:`Fetch.rollout_controls`."""
        hint = f"({self.horizon}, {self.n_control})"
        controls = as_float_array("controls", controls, ndim=2, shape_hint=hint)
        if controls.shape != (self.horizon, self.n_control):
            raise InputError(
                f"`controls` of domain {self.key!r} must have shape {hint}, one 7-D action "
                f"(dx, dy, dz, then 4 quaternion entries) per control step; got {controls.shape}."
            )
        controls = self.check_controls(controls)
        if initial is not None and np.size(initial) > 0:
            raise InputError(
                f"domain {self.key!r} has no initial-state parameters; pass `initial=None`."
            )
        model = self.model
        data = mujoco.MjData(model)
        joints = np.empty((self.horizon + 1, model.nq + model.nv))
        self.stepper.reset(data, self.start)
        grip = self.stepper.run(data, controls, joints)
        return Trajectory(states=np.hstack([grip, joints]), controls=controls)
