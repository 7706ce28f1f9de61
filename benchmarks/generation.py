"""Query-set generation speed: trajectories per second per core, --jobs 1 vs 2, n, and Fetch
against Gymnasium-Robotics' own FetchReach environment, all in one run.

For each domain it prints
- lds, driver (NumPy): the wall time for each ``--sizes`` n with ``--jobs`` 1
  and 2 (the issue asks for 500,000 queries in under 60 s);
- lunar_lander, tosser, fetch: the single-core rate (``batch_features`` in this
  process, one simulation thread: ``n_threads=1`` for the MuJoCo domains);
- ``generate_query_set`` wall time with ``--jobs 1`` and ``--jobs 2`` (a spawned
  process pool, startup included), the rate of each and the jobs-2 rate as a
  fraction of twice the single-core rate (the issue asks for at least 1 / 1.5);
  the projected time of 500,000 queries (1,000,000 trajectories) at the jobs-2
  rate, and on a 32-core Ray cluster at 32 x the single-core rate (ideal).

With fetch among the domains it also times Gymnasium-Robotics' ``FetchReach-v4``
(20 physics steps of 2 ms per control step) on trajectories of 150 control
steps with the same kind of held random actions, reset before each, and prints
its seconds per trajectory next to dempref's single-thread Fetch and the ratio
(``--no-gym``: skip).

Usage:
    python benchmarks/generation.py                       # all domains (about 15 min)
    python benchmarks/generation.py --domains lds,driver --sizes 10000,100000,500000
    python benchmarks/generation.py --domains fetch --physics-queries 400
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import time
import warnings
from typing import Any

import numpy as np

from dempref.domains import make
from dempref.queries.generation import generate_query_set

NUMPY_DOMAINS = ("lds", "driver")
PHYSICS_DOMAINS = ("lunar_lander", "tosser", "fetch")
THREADED = ("tosser", "fetch")  # their batch_features run simulation threads
PAPER_QUERIES = 500_000
CLUSTER_CORES = 32


def single_core_rate(name: str, n_trajectories: int, seed: int) -> float:
    """Trajectories per second of ``batch_features`` in this process, one thread."""
    domain = make(name, n_threads=1) if name in THREADED else make(name)
    try:
        params = domain.sample_params(n_trajectories, rng=seed)
        domain.batch_features(params[: min(8, n_trajectories)])  # warm up
        start = time.perf_counter()
        domain.batch_features(params)
        return n_trajectories / (time.perf_counter() - start)
    finally:
        domain.close()


def generation_seconds(name: str, n: int, jobs: int, seed: int) -> float:
    """Wall time of ``generate_query_set`` (chunks of n / 4 so that two workers share them)."""
    chunk = max(1, min(10_000, -(-n // 4)))
    start = time.perf_counter()
    generate_query_set(name, n, seed=seed, jobs=jobs, chunk_size=chunk)
    return time.perf_counter() - start


def gymnasium_fetch_seconds(n_trajectories: int, seed: int) -> float:
    """Seconds per 150-step trajectory of Gymnasium-Robotics' ``FetchReach-v4``."""
    import gymnasium as gym

    # Importing gymnasium_robotics prints notes about environments it registers.
    notes = io.StringIO()
    with (
        warnings.catch_warnings(),
        contextlib.redirect_stdout(notes),
        contextlib.redirect_stderr(notes),
    ):
        warnings.simplefilter("ignore")
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
        env = gym.make("FetchReach-v4")
    rng = np.random.default_rng(seed)
    try:
        env.reset(seed=seed)
        start = time.perf_counter()
        for _ in range(n_trajectories):
            env.reset(seed=seed)
            # 5 chunks of a (dx, dy, dz, gripper) action held 30 steps, as dempref's Fetch.
            for action in rng.uniform(-1.0, 1.0, (5, 4)).repeat(30, axis=0):
                env.step(action)
        return (time.perf_counter() - start) / n_trajectories
    finally:
        env.close()


def hours(seconds: float) -> str:
    """``seconds`` as a short human duration."""
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def bench_numpy_domain(name: str, args: argparse.Namespace) -> dict[str, Any]:
    """Wall time of each ``--sizes`` n with ``--jobs`` 1 and 2 (target: 500,000 in < 60 s)."""
    row: dict[str, Any] = {"domain": name, "seconds": {}}
    print(f"{name}:")
    for size in args.sizes:
        times = {jobs: generation_seconds(name, size, jobs, args.seed) for jobs in (1, 2)}
        row["seconds"][size] = times
        print(
            f"  n = {size:>9,}: --jobs 1 {times[1]:5.1f} s, --jobs 2 {times[2]:5.1f} s "
            f"({2 * size / times[2]:,.0f} trajectories/s)"
        )
    return row


def bench_physics_domain(name: str, args: argparse.Namespace) -> dict[str, Any]:
    """Single-core rate, --jobs 1 vs 2, the 1.5x check and paper-scale projections."""
    n = args.physics_queries
    per_core = single_core_rate(name, 2 * n, args.seed)
    row: dict[str, Any] = {"domain": name, "single_core_traj_per_s": per_core}
    print(f"{name}: {per_core:,.1f} trajectories/s on one core ({1 / per_core:.4f} s each)")
    # Spawning workers and building their simulators is paid once per run; the rate
    # of a long run is the rate after it. A 2-query run with 2 workers measures it.
    startup = {1: 0.0, 2: generation_seconds(name, 2, 2, args.seed)}
    row["jobs2_startup_seconds"] = startup[2]
    for jobs in (1, 2):
        seconds = generation_seconds(name, n, jobs, args.seed)
        rate = 2 * n / max(seconds - startup[jobs], 1e-9)
        row[f"jobs{jobs}_seconds"], row[f"jobs{jobs}_traj_per_s"] = seconds, rate
        print(
            f"  --jobs {jobs}: {n:,} queries in {seconds:.1f} s "
            f"({rate:,.1f} trajectories/s after {startup[jobs]:.1f} s of worker startup)"
        )
    efficiency = row["jobs2_traj_per_s"] / (2 * per_core)
    row["jobs2_vs_2x_single_core"] = efficiency
    verdict = "within" if efficiency >= 1 / 1.5 else "NOT within"
    print(f"  --jobs 2 rate / (2 x single core) = {efficiency:.2f} ({verdict} 1.5x)")
    paper_2 = 2 * PAPER_QUERIES / row["jobs2_traj_per_s"]
    paper_cluster = 2 * PAPER_QUERIES / (CLUSTER_CORES * per_core)
    row["paper_scale_seconds_2_cores"] = paper_2
    row["paper_scale_seconds_32_cores"] = paper_cluster
    print(
        f"  500,000 queries: {hours(paper_2)} with --jobs 2 here, "
        f"{hours(paper_cluster)} on {CLUSTER_CORES} cores (ideal)"
    )
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--domains", default=",".join(NUMPY_DOMAINS + PHYSICS_DOMAINS), help="comma-separated"
    )
    parser.add_argument(
        "--sizes",
        default="10000,100000,500000",
        help="query-set sizes timed for lds and driver (default 10000,100000,500000)",
    )
    parser.add_argument(
        "--physics-queries",
        type=int,
        default=1_000,
        help="queries of the lander/tosser/fetch rates (default 1,000)",
    )
    parser.add_argument(
        "--no-gym", action="store_true", help="skip timing Gymnasium-Robotics' FetchReach"
    )
    parser.add_argument(
        "--gym-trajectories", type=int, default=40, help="FetchReach trajectories (default 40)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", metavar="OUT.json", help="also write the figures as JSON")
    args = parser.parse_args()
    args.sizes = [int(size) for size in args.sizes.split(",") if size]
    names = [name.strip() for name in args.domains.split(",") if name.strip()]
    rows = [
        bench_numpy_domain(name, args)
        if name in NUMPY_DOMAINS
        else bench_physics_domain(name, args)
        for name in names
    ]
    if "fetch" in names and not args.no_gym:
        ours = 1.0 / single_core_rate("fetch", 4 * args.gym_trajectories, args.seed)
        theirs = gymnasium_fetch_seconds(args.gym_trajectories, args.seed)
        rows.append({"gymnasium_fetch_s_per_traj": theirs, "dempref_fetch_s_per_traj": ours})
        print(
            f"Fetch, one core: Gymnasium-Robotics FetchReach-v4 {theirs:.3f} s per trajectory "
            f"(150 steps x 20 x 2 ms), dempref {ours:.4f} s (150 x 5 x 2 ms): "
            f"{theirs / ours:.1f}x faster"
        )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(rows, handle, indent=2)


if __name__ == "__main__":
    main()
