"""Tosser: a MuJoCo hand tosses a capsule towards two baskets (DemPref's tosser domain)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dempref.domains._mujoco import (
    APP_RENDER_OPTIONS,
    OffscreenRenderer,
    frame_stride,
    mujoco,
    qpos_slice,
)
from dempref.domains.base import Domain, Notable, Presentation, Reading, Trajectory
from dempref.errors import InputError
from dempref.util._checks import as_float_array, check_positive_int

XML_PATH = Path(__file__).with_name("tosser.xml")

N_STEPS = 1000  # physics steps of 0.002 s per trajectory (2 s)
RECORD_START = 200  # the features use the states after steps 200..999
TOSS_STEPS = ((150, 175), (175, 200))  # steps of the first and second control chunk
N_QPOS = 5  # hand_lift, hand_tilt, capsule_z, capsule_y, capsule_roll
CAPSULE_Z, CAPSULE_Y, CAPSULE_ROLL = 2, 3, 4  # indices into qpos

# Normalizing constants (the authors' values); joint coordinates are
# displacements from the capsule body's rest pose at (0, -0.08, 1) m.
RANGE_SCALE = 0.25019166  # m of throw towards -y
ALTITUDE_SCALE = 0.18554402  # m of height
FLIPS_SCALE = 0.33866545  # turns of the capsule
BASKET_SCALE = 0.17801466  # of exp(-3 m^-1 * distance)
BASKET_Y = (-0.9, -1.4)  # m, capsule_y of the near and far baskets' centres
BASKET_Z = -0.85  # m, capsule_z of a capsule lying in a basket
BASKET_SHARPNESS = 3.0  # 1/m


BASKET_HALF_WIDTH = 0.1  # m, half the span of a basket's V along y
FLIP_TURNS = 0.5  # a half turn or more of the capsule is a flip a person sees


def _basket_distance(feature: np.ndarray) -> np.ndarray:
    """``basket`` -> distance of the landing from the nearest basket, in m."""
    closeness = np.clip(np.asarray(feature) * BASKET_SCALE, 1e-12, 1.0)
    return -np.log(closeness) / BASKET_SHARPNESS


def tosser_features(qpos: np.ndarray) -> np.ndarray:
    r"""Tosser features of the recorded joint positions.

    Args:
        qpos: ``(..., n_recorded, 5)`` joint positions after steps 200..999
            (``n_recorded = 800``), any leading batch axes.

    Returns:
        ``(..., 4)``: range ``-\min y / 0.2502``, altitude ``\max z / 0.1855``,
        flips ``\sum|\Delta\alpha| / 2\pi / 0.3387`` and basket
        ``\exp(-3 \|(\min(|y_T + 0.9|, |y_T + 1.4|), z_T + 0.85)\|) / 0.1780``, with
        ``y, z, \alpha`` the capsule's joint coordinates and ``T`` the last state.
    """
    y = qpos[..., CAPSULE_Y]
    z = qpos[..., CAPSULE_Z]
    roll = qpos[..., CAPSULE_ROLL]
    y_final, z_final = y[..., -1], z[..., -1]
    basket_dy = np.minimum(np.abs(y_final - BASKET_Y[0]), np.abs(y_final - BASKET_Y[1]))
    return np.stack(
        [
            -np.min(y, axis=-1) / RANGE_SCALE,
            np.max(z, axis=-1) / ALTITUDE_SCALE,
            np.sum(np.abs(np.diff(roll, axis=-1)), axis=-1) / (2 * np.pi) / FLIPS_SCALE,
            np.exp(-BASKET_SHARPNESS * np.hypot(basket_dy, z_final - BASKET_Z)) / BASKET_SCALE,
        ],
        axis=-1,
    )


class Tosser(Domain):
    r"""A hand on a mast tosses a capsule; the person judges throws and flips.

    ## Description
    A MuJoCo model (``tosser.xml``, 2 ms physics step). The hand's wrist sits
    at 0.7 m on a mast; it slides vertically (``hand_lift``, range -0.6..0.25 m)
    and tilts about x (``hand_tilt``, range -1.57..0.8 rad), each driven by a
    motor of gear 35 (so up to 35 N and 35 N·m) with ``ctrl`` in [-1, 1]. A
    capsule (radius 0.05 m, half-length 0.075 m, 1.7 kg) starts above the hand
    at body position (0, -0.08, 1) m and moves in the y-z plane (slides in z
    and y, roll about x). It falls onto the hand, which tosses it towards two
    baskets on the floor at y = -1 m and y = -1.5 m. A trajectory is 1000
    physics steps (2 s); the motors are on only in steps 150..199.

    ## Parameters
    9 values: 5 initial joint positions (the rest velocity is zero) within
    ``hand_lift`` (-0.2, 0.2) m, ``hand_tilt`` (-0.785, 0.785) rad,
    ``capsule_z`` (-0.1, 0.1) m, ``capsule_y`` (-0.1, -0.07) m and
    ``capsule_roll`` (-1.5, 1.5) rad; then 4 controls in [-1, 1]: ``u[0:2]``
    (lift, tilt) for steps 150..174, ``u[2:4]`` for steps 175..199, zero at
    every other step. :meth:`split_params` returns the per-step controls
    ``(n, 1000, 2)``; ``n_chunks = 2`` chunks of 2 controls, but the chunks are
    *not* spread over the horizon as in the base class.

    ## Features
    ``d = 4``, from the capsule's joint coordinates ``y, z`` (m) and roll
    ``α`` (rad) over the states after steps 200..999: ``range = -min y /
    0.25019166``, ``altitude = max z / 0.18554402``, ``flips = Σ|Δα| / (2π) /
    0.33866545`` and ``basket = exp(-3‖(min(|y_T + 0.9|, |y_T + 1.4|),
    z_T + 0.85)‖) / 0.17801466`` (see :func:`tosser_features`). Constants are
    DemPref's. On this model, 2,000 uniform-random trajectories give means
    (0.90, -3.67, 0.84, 0.75) and standard deviations (0.56, 0.51, 0.48, 0.44):
    the capsule rarely rises above its start after step 200, so ``altitude``
    is offset (only differences of features enter preferences) but scaled
    to order one.

    ## Rollouts
    :meth:`batch_features` runs MuJoCo's native multithreaded
    :func:`mujoco.rollout.rollout` (``n_threads`` threads, batches of
    ``batch_size`` trajectories), with the motors' commands as ``ctrl``;
    :meth:`rollout_controls` uses the same path for one trajectory. A state row
    is ``qpos (5)`` then ``qvel (5)``.

    ## Version
    v1 (dempref 0.1): MJCF written anew for MuJoCo 3 after the DemPref
    description; unchanged 2 ms time step; the mast is visual only.

    Args:
        n_threads: threads of the native batch rollout.
        batch_size: trajectories simulated at once in :meth:`batch_features`
            (each holds 1000 states of 11 floats, 88 kB; 256 take 22 MB).
    """

    name = "tosser"
    title = "Tosser: a hand tosses a capsule"
    presentation = Presentation(
        render_options=APP_RENDER_OPTIONS,
        # the app's tuned epsilons (dempref.app.facts.default_costs says how they were tuned)
        default_cost={"linear": 0.0941, "gp": 0.2990},
    )
    smooth = False  # contact physics / early episode ends: optimize gradient-free
    feature_names = ("range", "altitude", "flips", "basket")
    horizon = N_STEPS
    dt = 0.002  # s per physics step (the model's timestep)
    n_chunks = 2
    control_low = np.array([-1.0, -1.0])  # lift, tilt motor commands (x 35 N, x 35 N·m)
    control_high = np.array([1.0, 1.0])
    # hand_lift (m), hand_tilt (rad), capsule_z (m), capsule_y (m), capsule_roll (rad)
    initial_low = np.array([-0.2, -0.785, -0.1, -0.1, -1.5])
    initial_high = np.array([0.2, 0.785, 0.1, -0.07, 1.5])
    phrases = {
        "range": ("throws the capsule further", "throws the capsule less far"),
        "altitude": ("throws the capsule higher", "throws the capsule less high"),
        "flips": ("flips the capsule more often", "flips the capsule less often"),
        "basket": (  # exp(-3 distance): larger is closer
            "lands the capsule closer to a basket",
            "lands the capsule further from the baskets",
        ),
    }

    display_names = {
        "range": "how far it throws",
        "altitude": "how high it throws",
        "flips": "flips of the capsule",
        "basket": "landing near a basket",
    }
    readings = {
        "range": Reading(
            "distance it travels towards the baskets", "m", lambda f: np.asarray(f) * RANGE_SCALE
        ),
        # The capsule's body starts 1 m above the floor; altitude is its joint's height.
        "altitude": Reading(
            "height of its highest point after the toss",
            "m",
            lambda f: 1.0 + np.asarray(f) * ALTITUDE_SCALE,
        ),
        "flips": Reading(
            "number of turns of the capsule", "turns", lambda f: np.asarray(f) * FLIPS_SCALE
        ),
        "basket": Reading("distance of the landing from a basket", "m", _basket_distance),
    }

    def __init__(self, *, n_threads: int = 2, batch_size: int = 256) -> None:
        self.n_threads = check_positive_int("n_threads", n_threads)
        self.batch_size = check_positive_int("batch_size", batch_size)
        self.model = mujoco.MjModel.from_xml_path(str(XML_PATH))
        if self.model.nq != N_QPOS or self.model.nu != self.n_control:
            raise RuntimeError(f"{XML_PATH} does not hold the tosser model")
        if not np.isclose(self.model.opt.timestep, self.dt):
            raise RuntimeError(f"{XML_PATH} has timestep {self.model.opt.timestep}, not {self.dt}")
        self._datas = [mujoco.MjData(self.model) for _ in range(self.n_threads)]
        self._pool: mujoco.rollout.Rollout | None = None
        self._qpos = qpos_slice(self.model)
        self._qvel = slice(self._qpos.stop, self._qpos.stop + self.model.nv)
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        scratch = mujoco.MjData(self.model)
        self._rest_state = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, scratch, self._rest_state, spec)
        self._render_data = scratch
        self._renderer = OffscreenRenderer(self.model)

    def __getstate__(self) -> dict[str, Any]:
        # Simulators, thread pool and GL context are rebuilt on unpickling (e.g. in a worker).
        return {"n_threads": self.n_threads, "batch_size": self.batch_size}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state)

    # ----- parameters ------------------------------------------------------------------
    def split_params(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Split ``(n, 9)`` into initial joint positions ``(n, 5)`` and per-step
        controls ``(n, 1000, 2)``: chunk 0 on steps 150..174, chunk 1 on steps
        175..199, zero elsewhere."""
        initial = params[:, : self.n_initial]
        chunks = params[:, self.n_initial :].reshape(len(params), self.n_chunks, self.n_control)
        controls = np.zeros((len(params), self.horizon, self.n_control))
        for chunk, (start, stop) in enumerate(TOSS_STEPS):
            controls[:, start:stop, :] = chunks[:, chunk, None, :]
        return initial, controls

    @property
    def default_initial(self) -> np.ndarray:
        """Initial joint positions used when none are given: the centre of their bounds."""
        return (self.initial_low + self.initial_high) / 2

    # ----- simulation --------------------------------------------------------------------
    def _simulate(self, initial: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """Full-physics states after each step, ``(n, 1000, nstate)``, from initial joint
        positions ``(n, 5)`` at rest and per-step controls ``(n, 1000, 2)``."""
        initial_state = np.repeat(self._rest_state[None, :], len(initial), axis=0)
        initial_state[:, self._qpos] = initial
        # Zero warm start per trajectory, so results do not depend on which thread
        # simulated which trajectory before.
        warmstart = np.zeros((len(initial), self.model.nv))
        if self._pool is None:
            # nthread=0 runs on the calling thread (no pool) when one thread is asked for.
            threads = self.n_threads if self.n_threads > 1 else 0
            self._pool = mujoco.rollout.Rollout(nthread=threads)
        states, _ = self._pool.rollout(
            self.model,
            self._datas,
            initial_state,
            np.ascontiguousarray(controls, dtype=np.float64),
            initial_warmstart=warmstart,
        )
        return states

    def rollout_controls(
        self, controls: np.ndarray, *, initial: np.ndarray | None = None
    ) -> Trajectory:
        """Roll out one control per physics step.

        Args:
            controls: ``(1000, 2)`` motor commands in [-1, 1].
            initial: ``(5,)`` initial joint positions within the bounds (default
                :attr:`default_initial`).

        Returns:
            A :class:`Trajectory` with ``states`` ``(1001, 10)`` (``qpos``, ``qvel``;
            the initial state first) and the ``controls``.
        """
        controls = as_float_array(
            "controls", controls, ndim=2, shape_hint=f"({self.horizon}, {self.n_control})"
        )
        if controls.shape != (self.horizon, self.n_control):
            raise InputError(
                f"`controls` of domain 'tosser' must have shape ({self.horizon}, "
                f"{self.n_control}), one (lift, tilt) command per physics step; "
                f"got {controls.shape}."
            )
        if np.any(np.abs(controls) > 1.0 + 1e-9):
            raise InputError("`controls` of domain 'tosser' must lie within [-1, 1].")
        if initial is None:
            initial = self.default_initial
        initial = as_float_array("initial", initial, ndim=1, shape_hint=f"({self.n_initial},)")
        if initial.shape != (self.n_initial,):
            raise InputError(
                f"`initial` of domain 'tosser' must hold {self.n_initial} joint positions; "
                f"got {initial.shape[0]}."
            )
        tol = 1e-9
        if np.any(initial < self.initial_low - tol) or np.any(initial > self.initial_high + tol):
            raise InputError(
                "`initial` of domain 'tosser' must lie within the bounds "
                f"low={self.initial_low.tolist()}, high={self.initial_high.tolist()}."
            )
        controls = np.clip(controls, -1.0, 1.0)
        physics = self._simulate(initial[None, :], controls[None, :, :])[0]
        first = np.concatenate([initial, np.zeros(self.model.nv)])
        after = np.concatenate([physics[:, self._qpos], physics[:, self._qvel]], axis=1)
        return Trajectory(states=np.vstack([first, after]), controls=controls)

    def trajectory_features(self, trajectory: Trajectory) -> np.ndarray:
        """Features ``(4,)`` of a trajectory with states ``(1001, 10)``."""
        states = np.asarray(trajectory.states)
        if states.ndim != 2 or states.shape[0] != self.horizon + 1 or states.shape[1] < N_QPOS:
            raise InputError(
                f"`trajectory.states` of domain 'tosser' must have shape ({self.horizon + 1}, "
                f"{N_QPOS + self.model.nv}); got {states.shape}."
            )
        # Row k + 1 is the state after step k.
        return tosser_features(states[RECORD_START + 1 :, :N_QPOS])

    def notable(self, trajectory: Trajectory) -> list[Notable]:
        """A flip (the capsule turns half a turn or more after the toss) and a landing in a
        basket (it ends within a basket's span), in the order they happen."""
        qpos = np.asarray(trajectory.states)[RECORD_START + 1 :, :N_QPOS]
        found = []
        turns = np.cumsum(np.abs(np.diff(qpos[:, CAPSULE_ROLL]))) / (2 * np.pi)
        if len(turns) and turns[-1] >= FLIP_TURNS:
            step = RECORD_START + 1 + int(np.argmax(turns >= FLIP_TURNS))
            found.append(Notable("flip", "flips the capsule over", step * self.dt, "flips"))
        final_y = qpos[-1, CAPSULE_Y]
        for basket, name in zip(BASKET_Y, ("near", "far"), strict=True):
            if abs(final_y - basket) < BASKET_HALF_WIDTH:
                phrase = f"lands the capsule in the {name} basket"
                found.append(Notable("basket", phrase, self.horizon * self.dt))
        return found

    def batch_features(self, params: Any) -> np.ndarray:
        """Features ``(n, 4)`` of parameter vectors ``(n, 9)``, by batched native rollouts."""
        array = self.check_params(params)
        features = np.empty((len(array), self.d))
        for start in range(0, len(array), self.batch_size):
            batch = array[start : start + self.batch_size]
            initial, controls = self.split_params(batch)
            states = self._simulate(initial, controls)
            features[start : start + len(batch)] = tosser_features(
                states[:, RECORD_START:, self._qpos]
            )
        return features

    # ----- pictures ----------------------------------------------------------------------
    def render(
        self,
        trajectory: Trajectory,
        *,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        camera: str = "side",
        shadows: bool = True,
        reflections: bool = True,
    ) -> list[np.ndarray]:
        """Side-view RGB frames ``(height, width, 3)`` uint8 of a trajectory.

        The 1001 states (2 s) are subsampled to ``fps`` frames per second of
        simulated time (every 17th state at 30 fps: 59 frames). Safe from any
        thread: frames are drawn on the process's GL thread (:mod:`._mujoco`).
        ``shadows`` and ``reflections`` off make a frame several times cheaper
        (for previews).
        """
        states = np.asarray(trajectory.states)
        stride = frame_stride(self.dt, fps)
        nq, nv = self.model.nq, self.model.nv
        has_velocity = states.shape[1] >= nq + nv

        def set_state(data: mujoco.MjData, row: int) -> None:
            data.qpos[:] = states[row, :nq]
            data.qvel[:] = states[row, nq : nq + nv] if has_velocity else 0.0

        return self._renderer.frames(
            self._render_data,
            set_state,
            range(0, len(states), stride),
            width=width,
            height=height,
            camera=camera,
            shadows=shadows,
            reflections=reflections,
        )

    def close(self) -> None:
        """Free the renderer and the rollout thread pool (both are remade when needed)."""
        self._renderer.close()
        if self._pool is not None:
            self._pool.close()
            self._pool = None
