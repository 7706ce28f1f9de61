"""Where a Fetch trajectory's time goes, and what would make it faster at what cost.

One thread, the training scene, uniform-random parameters. It prints
- seconds per trajectory of dempref's Fetch control loop (150 control steps of
  5 physics steps of 2 ms);
- MuJoCo's own timers per physics step (collision narrow/broad phase,
  constraint solver, kinematics, ...), and their share of ``mj_step``;
- two bounds that keep the physics: the same trajectories with contacts
  disabled (not physics, the cost of everything but contacts), and a replay of
  the recorded mocap targets with the least Python possible (the loop's
  Python overhead);
- coarser collision hulls (``build_model(max_hull_vertices=N)``, MuJoCo's
  ``maxhullvert``): seconds per trajectory and how far the standardized
  features move (mean, 95th percentile and max of |change| over all features).

Usage: python benchmarks/fetch_physics.py [--n 200] [--seed 1] [--hulls 16,32,64,128]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dempref.domains.fetch import (
    N_SUBSTEPS,
    TRAIN_SCENE,
    Fetch,
    FetchStepper,
    build_model,
    mujoco,
)

TIMERS = (
    "mjTIMER_COL_NARROW",
    "mjTIMER_COL_BROAD",
    "mjTIMER_CONSTRAINT",
    "mjTIMER_POS_MAKE",
    "mjTIMER_POS_KINEMATICS",
    "mjTIMER_VELOCITY",
    "mjTIMER_POS_INERTIA",
    "mjTIMER_ADVANCE",
)


def simulate(model: mujoco.MjModel, controls: np.ndarray) -> tuple[float, np.ndarray]:
    """Seconds per trajectory and gripper paths ``(n, 151, 3)`` of ``controls`` ``(n, 150, 3)``."""
    stepper = FetchStepper(model, N_SUBSTEPS)
    start_state = stepper.start_state()
    data = mujoco.MjData(model)
    paths = np.empty((len(controls), controls.shape[1] + 1, 3))
    start = time.perf_counter()
    for index, actions in enumerate(controls):
        stepper.reset(data, start_state)
        paths[index] = stepper.run(data, actions)
    return (time.perf_counter() - start) / len(controls), paths


def timer_breakdown(model: mujoco.MjModel, controls: np.ndarray) -> dict[str, float]:
    """Microseconds per physics step by MuJoCo's timers, over the trajectories."""
    stepper = FetchStepper(model, N_SUBSTEPS)
    start_state = stepper.start_state()
    data = mujoco.MjData(model)
    totals = dict.fromkeys(("mjTIMER_STEP", *TIMERS), 0.0)
    steps = 0
    for actions in controls:
        stepper.reset(data, start_state)
        stepper.run(data, actions)
        for name in totals:
            totals[name] += data.timer[int(getattr(mujoco.mjtTimer, name))].duration
        steps += data.timer[int(mujoco.mjtTimer.mjTIMER_STEP)].number
    return {name: 1e6 * total / steps for name, total in totals.items()}


def replay_seconds(model: mujoco.MjModel, controls: np.ndarray) -> float:
    """Seconds per trajectory replaying the recorded mocap targets, no other Python."""
    stepper = FetchStepper(model, N_SUBSTEPS)
    start_state = stepper.start_state()
    data = mujoco.MjData(model)
    targets = []
    for actions in controls:
        stepper.reset(data, start_state)
        poses = []
        for action in actions:  # one control step at a time, keeping the target it set
            stepper.run(data, action[None])
            poses.append((data.mocap_pos[0].copy(), data.mocap_quat[0].copy()))
        targets.append(poses)
    start = time.perf_counter()
    for poses in targets:
        stepper.reset(data, start_state)
        mocap_pos, mocap_quat = data.mocap_pos, data.mocap_quat
        for position, quaternion in poses:
            mocap_pos[0], mocap_quat[0] = position, quaternion
            mujoco.mj_step(model, data, nstep=N_SUBSTEPS)
    return (time.perf_counter() - start) / len(controls)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=200, help="trajectories (default 200)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the parameters")
    parser.add_argument("--hulls", default="16,32,64,128", help="max_hull_vertices to try")
    args = parser.parse_args()

    domain = Fetch(n_threads=1)
    _, controls = domain.split_params(domain.sample_params(args.n, rng=args.seed))
    model = build_model(TRAIN_SCENE)
    seconds, paths = simulate(model, controls)
    features = domain.features_from_gripper(paths)
    print(f"Fetch, one thread: {seconds * 1e3:.2f} ms per trajectory ({args.n} trajectories)")

    timers = timer_breakdown(model, controls[: min(40, args.n)])
    step = timers.pop("mjTIMER_STEP")
    print(f"MuJoCo timers, per physics step (mj_step {step:.1f} us):")
    for name, micro in timers.items():
        print(
            f"  {name.removeprefix('mjTIMER_').lower():16s} {micro:6.2f} us ({micro / step:4.0%})"
        )

    no_contact = build_model(TRAIN_SCENE)
    no_contact.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    print(f"contacts disabled (not the physics): {simulate(no_contact, controls)[0] * 1e3:.2f} ms")
    replay = replay_seconds(model, controls)
    print(
        f"replay of the mocap targets, least Python: {replay * 1e3:.2f} ms "
        f"(the loop's Python costs {(seconds - replay) * 1e3:.2f} ms per trajectory)"
    )

    print("coarser collision hulls (changes the physics):")
    for vertices in (int(v) for v in args.hulls.split(",") if v):
        coarse_seconds, coarse_paths = simulate(
            build_model(TRAIN_SCENE, max_hull_vertices=vertices), controls
        )
        change = np.abs(domain.features_from_gripper(coarse_paths) - features)
        print(
            f"  max_hull_vertices {vertices:4d}: {coarse_seconds * 1e3:.2f} ms per trajectory; "
            f"|feature change| mean {change.mean():.4f}, "
            f"p95 {np.quantile(change, 0.95):.4f}, max {change.max():.3f}"
        )
    domain.close()


if __name__ == "__main__":
    main()
