"""Fetch Reach: the Fetch arm reaches for a goal on a table past an obstacle (MuJoCo)."""

from __future__ import annotations

import importlib.util
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from dempref.domains._mujoco import (
    APP_RENDER_OPTIONS,
    OffscreenRenderer,
    frame_stride,
    mujoco,
)
from dempref.domains.base import Domain, Notable, Presentation, Reading, Trajectory
from dempref.errors import DependencyNotInstalled, InputError
from dempref.util._checks import as_float_array, check_positive_int

# ----- Gymnasium-Robotics' FetchReach, reproduced step for step -----------------------------
# (gymnasium_robotics 1.4.2: envs/fetch/fetch_env.py, envs/fetch/reach.py, utils/mujoco_utils.py)
MODEL_TIMESTEP = 0.002  # s, reach.xml's physics step (unchanged)
N_SUBSTEPS = (
    5  # physics steps per control step: 5 x 2 ms = 0.01 s (the paper's Fetch; Gymnasium: 20)
)
ACTION_SCALE = 0.05  # m of mocap-target offset per unit of action
GRIPPER_ROTATION = np.array([1.0, 0.0, 1.0, 0.0])  # added to the gripper's quaternion each step
BASE_QPOS = {"robot0:slide0": 0.4049, "robot0:slide1": 0.48, "robot0:slide2": 0.0}  # m
SETUP_OFFSET = np.array([-0.498, 0.005, -0.431 + 0.2])  # m, start move (gripper_extra_height 0.2)
SETUP_STEPS, SETUP_SUBSTEPS = 10, 20  # Gymnasium's start move: 10 steps of 20 x 2 ms
GRIPPER_BODY = "robot0:gripper_link"  # welded to the mocap target
GRIP_SITE = "robot0:grip"  # the gripper position g of the features
FINGER_JOINTS = ("robot0:l_gripper_finger_joint", "robot0:r_gripper_finger_joint")  # blocked

HORIZON = 150  # control steps (1.5 s)
# Standardization of the raw features: feature = (raw - FEATURE_MEAN) / FEATURE_STD, with the
# mean and the population (ddof=0) standard deviation of the raw features of 2,000
# trajectories of the training scene whose parameters are uniform in the box, drawn with
# `Fetch().sample_params(2000, rng=0)` (MuJoCo 3.11.0, gymnasium-robotics 1.4.2 assets).
# Re-measure with `python benchmarks/measure_fetch_constants.py`. FetchTest uses the same
# constants, so that a weight vector means the same in both scenes.
FEATURE_MEAN = np.array([-16.13919146, -3.13256621, 13.45816492])
FEATURE_STD = np.array([2.42616382, 0.45152497, 3.8688901])


def _assets_dir() -> Path:
    """The Fetch MJCF folder of Gymnasium-Robotics, found without importing the package
    (its import registers every environment and prints deprecation notes)."""
    found = importlib.util.find_spec("gymnasium_robotics")
    if found is None or not found.submodule_search_locations:
        raise DependencyNotInstalled("gymnasium-robotics", "domains")
    folder = Path(next(iter(found.submodule_search_locations))) / "envs" / "assets" / "fetch"
    if not (folder / "reach.xml").is_file():
        raise DependencyNotInstalled("gymnasium-robotics (with its Fetch assets)", "domains")
    return folder


GOAL_REACHED = 0.05  # m: the gripper this close to the goal has reached it
TABLE_TOUCH = 0.02  # m: the gripper this close above the table top touches it


def _raw(index: int, feature: np.ndarray) -> np.ndarray:
    return np.asarray(feature) * FEATURE_STD[index] + FEATURE_MEAN[index]


def _goal_distance(feature: np.ndarray) -> np.ndarray:
    """``goal`` -> the gripper's distance from the goal, in m."""
    return -np.log(np.clip(-_raw(0, feature) / 25.0, 1e-12, 1.0))


def _height(feature: np.ndarray) -> np.ndarray:
    """``table`` -> the gripper's height above the table top, in m (the feature measures
    from the table's centre, half its height below the top)."""
    half_height = FetchScene.table_half_size[2]
    return -np.log(np.clip(-_raw(1, feature) / 5.0, 1e-12, 1.0)) - half_height


def _box_distance(feature: np.ndarray) -> np.ndarray:
    """``obstacle`` -> the gripper's distance from the box's centre, in m."""
    return -np.log(np.clip(1.0 - _raw(2, feature) / 40.0, 1e-12, 1.0))


@dataclass(frozen=True)
class FetchScene:
    """Where the table, the obstacle and the goal are; positions and half-sizes in m."""

    table_pos: tuple[float, float, float] = (1.5, 0.75, 0.1)
    table_half_size: tuple[float, float, float] = (0.3, 0.706, 0.3)
    obstacle_pos: tuple[float, float, float] = (1.55, 0.9, 0.53)
    obstacle_half_size: tuple[float, float, float] = (0.2, 0.2, 0.44)
    goal: tuple[float, float, float] = (1.4, 0.5, 0.4)


TRAIN_SCENE = FetchScene()
TEST_SCENE = FetchScene(
    obstacle_pos=(1.6, 0.4, 0.53), obstacle_half_size=(0.15, 0.2, 0.22), goal=(1.31, 1.06, 0.4)
)


def build_model(scene: FetchScene, *, max_hull_vertices: int | None = None) -> mujoco.MjModel:
    """Gymnasium-Robotics' ``reach.xml`` with the scene's table, obstacle and goal.

    The table (Gymnasium's ``table0``) is moved and resized and collides with the
    arm. The obstacle is a *visual* box (no contacts): the arm may pass through
    it and the obstacle feature scores how near the gripper comes. The goal is a
    red site. Gymnasium's random-target site and the mocap cross-hairs are made
    invisible; the floor is drawn larger (planes collide everywhere anyway).

    ``max_hull_vertices``: cap the vertices of each collision mesh's convex hull
    (MuJoCo's ``maxhullvert``). This *changes the physics* (coarser collision
    shapes, faster contacts); ``None`` (what :class:`Fetch` uses) keeps
    Gymnasium's hulls. ``benchmarks/fetch_physics.py`` measures speed and feature
    changes.
    """
    spec = mujoco.MjSpec.from_file(str(_assets_dir() / "reach.xml"))
    if max_hull_vertices is not None:
        cap = check_positive_int("max_hull_vertices", max_hull_vertices, minimum=4)
        for mesh in spec.meshes:
            mesh.maxhullvert = cap
    table = spec.body("table0")
    table.pos = list(scene.table_pos)
    table.geoms[0].size = list(scene.table_half_size)
    obstacle = spec.worldbody.add_body(name="obstacle", pos=list(scene.obstacle_pos))
    obstacle.add_geom(
        name="obstacle",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(scene.obstacle_half_size),
        rgba=[0.25, 0.35, 0.85, 0.6],
        contype=0,
        conaffinity=0,
    )
    spec.worldbody.add_site(
        name="goal", pos=list(scene.goal), size=[0.03, 0.03, 0.03], rgba=[1.0, 0.1, 0.1, 1.0]
    )
    spec.site("target0").rgba = [0.0, 0.0, 0.0, 0.0]
    for geom in spec.body("robot0:mocap").geoms:
        geom.rgba = [0.0, 0.0, 0.0, 0.0]
    spec.geom("floor0").size = [1.5, 1.5, 1.0]
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    model = spec.compile()
    if not np.isclose(model.opt.timestep, MODEL_TIMESTEP):
        raise RuntimeError(f"reach.xml has timestep {model.opt.timestep}, not {MODEL_TIMESTEP}")
    reset_mocap_welds(model)
    return model


def reset_mocap_welds(model: mujoco.MjModel) -> None:
    """Weld the gripper *onto* the mocap target (zero offset), as Gymnasium's
    ``reset_mocap_welds`` does; compiled, the weld keeps the qpos0 offset."""
    for index in range(model.neq):
        if model.eq_type[index] == mujoco.mjtEq.mjEQ_WELD:
            model.eq_data[index, :7] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]


class FetchStepper:
    """Gymnasium-Robotics' FetchReach control step on a model (gripper blocked).

    One control step with action ``a``: the mocap target is put on the gripper
    body's current pose, moved by ``0.05 a`` m, its quaternion plus (1, 0, 1, 0)
    (MuJoCo normalizes it); ``n_substeps`` physics steps run; the blocked
    fingers are reset to 0 and the positions recomputed.

    Args:
        model: a Fetch model (e.g. :func:`build_model`).
        n_substeps: physics steps per control step.
    """

    def __init__(self, model: mujoco.MjModel, n_substeps: int) -> None:
        self.model = model
        self.n_substeps = n_substeps
        self._gripper = model.body(GRIPPER_BODY).id
        self._grip = model.site(GRIP_SITE).id
        addresses = sorted(int(model.joint(name).qposadr[0]) for name in FINGER_JOINTS)
        contiguous = addresses == list(range(addresses[0], addresses[-1] + 1))
        # A slice writes faster than an index array; both zero the same entries.
        self._fingers: slice | np.ndarray = (
            slice(addresses[0], addresses[-1] + 1) if contiguous else np.array(addresses)
        )

    def start_state(self) -> tuple[float, np.ndarray, np.ndarray]:
        """Gymnasium's initial ``(time, qpos, qvel)``: base placed, then the gripper moved
        to 0.2 m above its rest height by 10 steps of 20 x 2 ms towards a mocap target."""
        data = mujoco.MjData(self.model)
        for name, value in BASE_QPOS.items():
            data.qpos[self.model.joint(name).qposadr[0]] = value
        mujoco.mj_forward(self.model, data)
        mujoco.mj_forward(self.model, data)
        data.mocap_pos[0] = SETUP_OFFSET + data.site_xpos[self._grip]
        data.mocap_quat[0] = GRIPPER_ROTATION
        for _ in range(SETUP_STEPS):
            mujoco.mj_step(self.model, data, nstep=SETUP_SUBSTEPS)
        return float(data.time), data.qpos.copy(), data.qvel.copy()

    def reset(self, data: mujoco.MjData, start: tuple[float, np.ndarray, np.ndarray]) -> None:
        """Put ``data`` in the start state the way Gymnasium's ``reset`` does."""
        mujoco.mj_resetData(self.model, data)
        data.time, data.qpos[:], data.qvel[:] = start[0], start[1], start[2]
        mujoco.mj_forward(self.model, data)

    def run(
        self, data: mujoco.MjData, actions: np.ndarray, states: np.ndarray | None = None
    ) -> np.ndarray:
        """Apply ``actions`` ``(T, 3)`` from the state in ``data``.

        Returns:
            gripper positions ``(T + 1, 3)`` in m, the current one first. If
            ``states`` ``(T + 1, nq + nv)`` is given, ``qpos, qvel`` are written into it.
        """
        model, n_substeps = self.model, self.n_substeps
        # Views into ``data`` and the bound functions, taken once: the loop below runs
        # 150 times per trajectory and its Python overhead is a few % of the physics.
        mocap_pos, mocap_quat = data.mocap_pos[0], data.mocap_quat[0]
        gripper_pos, gripper_quat = data.xpos[self._gripper], data.xquat[self._gripper]
        grip_site, qpos, qvel = data.site_xpos[self._grip], data.qpos, data.qvel
        offsets = ACTION_SCALE * np.asarray(actions, dtype=float)
        step, kinematics, add = mujoco.mj_step, mujoco.mj_kinematics, np.add
        fingers = self._fingers
        grip = np.empty((len(actions) + 1, 3))
        grip[0] = grip_site
        if states is not None:
            states[0, : model.nq], states[0, model.nq :] = qpos, qvel
        for index, offset in enumerate(offsets, start=1):
            add(gripper_pos, offset, out=mocap_pos)
            add(gripper_quat, GRIPPER_ROTATION, out=mocap_quat)
            step(model, data, n_substeps)
            qpos[fingers] = 0.0
            # Gymnasium calls mj_forward here. Only positions are read before the next
            # mj_step, which recomputes the rest and reads no output of mj_forward
            # (not even the warm start), so kinematics alone gives identical results.
            kinematics(model, data)
            grip[index] = grip_site
            if states is not None:
                states[index, : model.nq], states[index, model.nq :] = qpos, qvel
        return grip


def fetch_raw_features(grip: np.ndarray, scene: FetchScene) -> np.ndarray:
    r"""Unstandardized Fetch features of gripper positions.

    Args:
        grip: ``(..., n_states, 3)`` gripper positions (m), initial state included.
        scene: where the goal, table and obstacle are.

    Returns:
        ``(..., 3)``, means over the states of: goal ``-25 e^{-\|g - goal\|}``,
        table ``-5 e^{-|g_z - table_z|}`` and obstacle
        ``40 (1 - e^{-\|g - obstacle\|})`` (``table_z``, ``obstacle``: the centres).
    """
    goal = np.linalg.norm(grip - np.asarray(scene.goal), axis=-1)
    table = np.abs(grip[..., 2] - scene.table_pos[2])
    obstacle = np.linalg.norm(grip - np.asarray(scene.obstacle_pos), axis=-1)
    return np.stack(
        [
            np.mean(-25.0 * np.exp(-goal), axis=-1),
            np.mean(-5.0 * np.exp(-table), axis=-1),
            np.mean(40.0 * (1.0 - np.exp(-obstacle)), axis=-1),
        ],
        axis=-1,
    )


class Fetch(Domain):
    r"""The Fetch arm moves its gripper towards a goal on a table, past an obstacle.

    ## Description
    Gymnasium-Robotics' FetchReach model (``reach.xml`` and its meshes, 2 ms
    physics step) with the gripper blocked, the table (collides) centred at
    (1.5, 0.75, 0.1) m with half-size (0.3, 0.706, 0.3) m, a box obstacle
    centred at (1.55, 0.9, 0.53) m with half-size (0.2, 0.2, 0.44) m, and the
    goal at (1.4, 0.5, 0.4) m on the table top. The arm starts where FetchReach
    starts, the gripper at about (1.34, 0.75, 0.53) m. The obstacle is visual
    only (no contacts): the start pose puts the wrist and gripper 3-4 cm inside
    it, so a solid box would shove the arm before any action; the obstacle
    feature scores how near the gripper comes instead.
    The gripper is welded to a mocap target: each control step puts the target
    on the gripper, moves it by ``0.05 a`` m (orientation fixed) and runs 5
    physics steps (0.01 s), as Gymnasium's ``step`` does with 20. ``T = 150``.

    ## Parameters
    15 values in [-1, 1]: 5 chunks of an action ``(dx, dy, dz)``, each held
    for 30 control steps.

    ## Features
    ``d = 3``, from the gripper position ``g`` (site ``robot0:grip``) over the
    151 states, initial one included (see :func:`fetch_raw_features`): goal
    ``-25 exp(-‖g - goal‖)``, table ``-5 exp(-|g_z - 0.1|)``, obstacle
    ``40 (1 - exp(-‖g - obstacle‖))``, averaged; then standardized,
    ``(raw - FEATURE_MEAN) / FEATURE_STD``, with constants measured on 2,000
    uniform-random trajectories of this scene (mean 0, standard deviation 1;
    :class:`FetchTest` uses the same constants).

    ## Rollouts
    The control is state feedback (the target is re-placed on the gripper every
    step), so it cannot be given to :func:`mujoco.rollout.rollout` as an
    open-loop ``ctrl`` or mocap sequence. (One rollout call per control step
    with the mocap pose as its control is possible, but measured no faster and
    drops the solver's warm start between calls.) Each trajectory is a loop of
    ``mj_step(nstep=5)`` calls, identical to Gymnasium's ``step`` (tested);
    :meth:`batch_features` runs ``n_threads`` loops at once in threads (MuJoCo
    releases the GIL while stepping). A state row is ``g (3)``, ``qpos (15)``,
    ``qvel (15)``.

    ## Version
    v1 (dempref 0.1): gymnasium-robotics 1.4.2 assets, MuJoCo 3.11.

    Args:
        n_threads: threads simulating trajectories in :meth:`batch_features`.
    """

    name = "fetch"
    title = "Fetch: an arm reaching past a box"
    presentation = Presentation(
        render_options=APP_RENDER_OPTIONS,
        live="arm",
        # the app's tuned epsilons (dempref.app.facts.default_costs says how they were tuned)
        default_cost={"linear": 0.1568, "gp": 0.1953},
    )
    smooth = False  # contact physics / early episode ends: optimize gradient-free
    feature_names = ("goal", "table", "obstacle")
    horizon = HORIZON
    dt = N_SUBSTEPS * MODEL_TIMESTEP  # s per control step
    n_chunks = 5
    control_low = np.array([-1.0, -1.0, -1.0])  # x 0.05 m of target offset per step
    control_high = np.array([1.0, 1.0, 1.0])
    scene: ClassVar[FetchScene] = TRAIN_SCENE
    teleoperation = "server"  # MuJoCo runs on the server (dempref.app.teleop)
    rollout_seconds = 0.05  # 200 random tries took 10.2 s in a fresh server, 2 threads
    phrases = {
        "goal": ("stays further from the goal on average", "stays closer to the goal on average"),
        "table": (
            "keeps the gripper higher above the table",
            "keeps the gripper lower, nearer the table",
        ),
        "obstacle": ("keeps further from the box", "comes closer to the box"),
    }
    display_names = {
        "goal": "distance from the goal",
        "table": "height above the table",
        "obstacle": "distance from the box",
    }
    readings = {
        "goal": Reading("distance from the goal", "m", _goal_distance),
        "table": Reading("height above the table", "m", _height),
        "obstacle": Reading("distance from the box's centre", "m", _box_distance),
    }
    reference_weights = (-0.9, -0.3, 0.6)  # the paper's demonstration runs

    def __init__(self, *, n_threads: int = 2) -> None:
        self.n_threads = check_positive_int("n_threads", n_threads)
        self.model = build_model(self.scene)
        self.stepper = FetchStepper(self.model, N_SUBSTEPS)
        self.start = self.stepper.start_state()
        self._datas = [mujoco.MjData(self.model) for _ in range(self.n_threads)]
        self._executor: ThreadPoolExecutor | None = None
        self._render_data = mujoco.MjData(self.model)
        self._renderer = OffscreenRenderer(self.model)

    def __getstate__(self) -> dict[str, Any]:
        # Simulators, threads and GL context are rebuilt on unpickling (e.g. in a worker).
        return {"n_threads": self.n_threads}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state)

    @property
    def goal(self) -> np.ndarray:
        """Goal position (m), ``(3,)``."""
        return np.array(self.scene.goal)

    @property
    def obstacle(self) -> np.ndarray:
        """Obstacle centre (m), ``(3,)``."""
        return np.array(self.scene.obstacle_pos)

    @property
    def start_gripper(self) -> np.ndarray:
        """Gripper position (m) of the start state, ``(3,)``."""
        data = mujoco.MjData(self.model)
        self.stepper.reset(data, self.start)
        return data.site_xpos[self.model.site(GRIP_SITE).id].copy()

    def features_from_gripper(self, grip: np.ndarray) -> np.ndarray:
        """Standardized features ``(..., 3)`` of gripper positions ``(..., n_states, 3)``."""
        return (fetch_raw_features(grip, self.scene) - FEATURE_MEAN) / FEATURE_STD

    # ----- rollouts ------------------------------------------------------------------------
    def rollout_controls(
        self, controls: np.ndarray, *, initial: np.ndarray | None = None
    ) -> Trajectory:
        """Roll out one action per control step.

        Args:
            controls: ``(150, 3)`` actions in [-1, 1].
            initial: must be ``None`` or empty (the arm always starts in the same state).

        Returns:
            A :class:`Trajectory` with ``states`` ``(151, 33)``: gripper position,
            ``qpos``, ``qvel``; the initial state first.
        """
        controls = as_float_array(
            "controls", controls, ndim=2, shape_hint=f"({self.horizon}, {self.n_control})"
        )
        if controls.shape != (self.horizon, self.n_control):
            raise InputError(
                f"`controls` of domain {self.name!r} must have shape ({self.horizon}, "
                f"{self.n_control}), one (dx, dy, dz) action per control step; "
                f"got {controls.shape}."
            )
        if np.any(np.abs(controls) > 1.0 + 1e-9):
            raise InputError(f"`controls` of domain {self.name!r} must lie within [-1, 1].")
        if initial is not None and np.size(initial) > 0:
            raise InputError(
                f"domain {self.name!r} has no initial-state parameters; pass `initial=None`."
            )
        controls = np.clip(controls, -1.0, 1.0)
        model = self.model
        data = mujoco.MjData(model)
        joints = np.empty((self.horizon + 1, model.nq + model.nv))
        self.stepper.reset(data, self.start)
        grip = self.stepper.run(data, controls, joints)
        return Trajectory(states=np.hstack([grip, joints]), controls=controls)

    def trajectory_features(self, trajectory: Trajectory) -> np.ndarray:
        """Features ``(3,)`` of a trajectory (its first 3 state columns are the gripper)."""
        states = np.asarray(trajectory.states)
        if states.ndim != 2 or states.shape[1] < 3 or len(states) < 1:
            raise InputError(
                f"`trajectory.states` of domain {self.name!r} must have shape (n_states, 33) "
                f"with the gripper position first; got {states.shape}."
            )
        return self.features_from_gripper(states[:, :3])

    def notable(self, trajectory: Trajectory) -> list[Notable]:
        """The gripper going into the box (the box does not stop it), reaching the goal and
        touching the table top, each at its first time, in the order they happen."""
        grip = np.asarray(trajectory.states)[:, :3]
        scene = self.scene
        box = np.abs(grip - np.asarray(scene.obstacle_pos)) < np.asarray(scene.obstacle_half_size)
        table = np.abs(grip[:, :2] - np.asarray(scene.table_pos[:2])) < scene.table_half_size[:2]
        top = scene.table_pos[2] + scene.table_half_size[2]
        events = {
            ("box", "goes into the box"): box.all(axis=1),
            ("goal", "reaches the goal"): (
                np.linalg.norm(grip - np.asarray(scene.goal), axis=1) < GOAL_REACHED
            ),
            ("table", "touches the table"): table.all(axis=1) & (grip[:, 2] < top + TABLE_TOUCH),
        }
        found = [
            Notable(kind, phrase, float(np.argmax(when)) * self.dt)
            for (kind, phrase), when in events.items()
            if when.any()
        ]
        return sorted(found, key=lambda event: event.time)

    def gripper_paths(self, params: Any) -> np.ndarray:
        """Gripper positions ``(n, 151, 3)`` (m) of parameter vectors ``(n, 15)``."""
        array = self.check_params(params)
        _, controls = self.split_params(array)
        grip = np.empty((len(array), self.horizon + 1, 3))

        def simulate(first: int, stride: int) -> None:
            data = self._datas[first]
            for index in range(first, len(array), stride):
                self.stepper.reset(data, self.start)
                grip[index] = self.stepper.run(data, controls[index])

        if self.n_threads == 1 or len(array) == 1:
            simulate(0, 1)
        else:
            if self._executor is None:
                self._executor = ThreadPoolExecutor(self.n_threads, thread_name_prefix="fetch")
            jobs = [
                self._executor.submit(simulate, w, self.n_threads) for w in range(self.n_threads)
            ]
            for job in jobs:
                job.result()
        return grip

    def batch_features(self, params: Any) -> np.ndarray:
        """Standardized features ``(n, 3)`` of parameter vectors ``(n, 15)``."""
        return self.features_from_gripper(self.gripper_paths(params))

    # ----- pictures ----------------------------------------------------------------------
    def render(
        self,
        trajectory: Trajectory,
        *,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        camera: str | None = None,
        shadows: bool = True,
        reflections: bool = True,
    ) -> list[np.ndarray]:
        """RGB frames ``(height, width, 3)`` uint8 of the arm, table, obstacle and goal.

        The 151 states (0.01 s apart) are subsampled to ``fps`` frames per second of
        simulated time (every 3rd state at 30 fps: 51 frames). ``camera``: a camera of
        the model by name, or ``None`` for a view from the front left of the robot.
        Safe from any thread: frames are drawn on the process's GL thread
        (:mod:`._mujoco`). ``shadows`` and ``reflections`` off make frames cheaper.
        """
        states = np.asarray(trajectory.states)
        model = self.model
        if states.ndim != 2 or states.shape[1] < 3 + model.nq:
            raise InputError(
                f"`trajectory.states` of domain {self.name!r} must hold the gripper position "
                f"and qpos ({3 + model.nq} columns at least); got shape {states.shape}."
            )
        view: str | mujoco.MjvCamera
        if camera is None:
            view = mujoco.MjvCamera()
            view.lookat[:] = (1.25, 0.75, 0.55)  # m
            view.distance = 2.4  # m
            view.azimuth = 150.0  # degrees
            view.elevation = -22.0  # degrees
        else:
            view = camera

        def set_state(data: mujoco.MjData, row: int) -> None:
            data.qpos[:] = states[row, 3 : 3 + model.nq]

        return self._renderer.frames(
            self._render_data,
            set_state,
            range(0, len(states), frame_stride(self.dt, fps)),
            width=width,
            height=height,
            camera=view,
            shadows=shadows,
            reflections=reflections,
        )

    def close(self) -> None:
        """Free the renderer and the worker threads (both are remade when needed)."""
        self._renderer.close()
        if self._executor is not None:
            self._executor.shutdown()
            self._executor = None


class FetchTest(Fetch):
    """Fetch with the test scene: obstacle at (1.6, 0.4, 0.53) m, half-size (0.15, 0.2, 0.22) m,
    goal at (1.31, 1.06, 0.4) m. Same arm, start, parameters and standardization constants
    as :class:`Fetch` (measured on the training scene)."""

    name = "fetch_test"
    title = "Fetch in another scene"
    scene = TEST_SCENE
