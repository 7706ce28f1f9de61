"""How long a paper-scale sweep takes, projected from a measured sample of its runs.

    python benchmarks/sweep_projection.py                      # ig-vs-vr --paper-scale
    python benchmarks/sweep_projection.py --per-group 2 --jobs 2

Plans the sweep exactly as ``dempref experiment NAME --paper-scale`` does
(100 runs per domain and variant, 500,000-query sets), runs the first
``--per-group`` runs of every (domain, variant) through the experiment's own
code in ``--jobs`` worker processes at once, and projects the whole sweep:

* on this machine: the mean wall time of a run (measured while the workers
  share the cores) times the runs, over the workers; and the same from the
  runs' CPU time over the cores, which moves less with other load;
* on Ray with ``--ray-cores`` cores: the runs' CPU time over the cores (each
  task one core; runs are independent, so this is the ideal the cluster
  approaches once the sets are on every node).

Query-set generation is excluded, as the target says: it is done (or found
in the cache) first and its time printed apart. LDS and Driver sets are
generated at full size in seconds. Tosser's and Fetch's take 35 min and 3 h
on two cores, so unless their 500,000-query sets are cached, their runs use
a stand-in of the same size: 500,000 random pairs of the trajectories of a
small generated set of the domain (``--proxy-from`` queries), i.e. the same
number of candidates with the domain's own features. A run's time depends on
the set's size, ``d`` and the feature distribution, not on how the set was
made; the stand-in is marked in the output.
"""

import argparse
import json
import multiprocessing
import os
import sys
import tempfile
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from dempref.experiments import get
from dempref.experiments.base import execute, plan
from dempref.experiments.spec import Settings
from dempref.queries.generation import cache_path, cached_query_set, is_valid_set
from dempref.queries.sets import QuerySet

FAST_TO_GENERATE = ("lds", "driver")
"""Domains whose 500,000-query sets take seconds (vectorized NumPy simulators)."""

_STAND_INS: dict[str, str] = {}


def _use_stand_ins(stand_ins: dict[str, str]) -> None:
    """Worker initializer: the experiment's query sets of these domains come from these files,
    and the kernels are loaded before any run is timed."""
    from dempref.experiments import common

    _STAND_INS.update(stand_ins)
    real = common._query_set

    def query_set(domain, n, seed, cache_dir):
        if domain in _STAND_INS:
            return _load(_STAND_INS[domain])
        return real(domain, n, seed, cache_dir)

    common._query_set = query_set
    from dempref.core.acquisition import get_acquisition
    from dempref.core.belief import BeliefSamples
    from dempref.core.choice import Strict, Weak
    from dempref.core.objective import Objective
    from dempref.core.search import select_query

    rng = np.random.default_rng(0)
    warm = QuerySet.from_queries(rng.normal(size=(1000, 2, 3)))
    for model in (Strict(), Weak()):
        for name in ("information", "volume"):
            samples = BeliefSamples(rng.normal(size=(10, 3)))
            select_query(warm, Objective(samples, model, get_acquisition(name)))


_LOADED: dict[str, QuerySet] = {}


def _load(path: str) -> QuerySet:
    if path not in _LOADED:
        _LOADED[path] = QuerySet.load(path)
    return _LOADED[path]


def _timed_run(name, spec, settings):
    wall, cpu = time.perf_counter(), time.process_time()
    rows = execute(get(name), spec, settings)
    return spec, time.perf_counter() - wall, time.process_time() - cpu, len(rows) - 1


def _ready(_):
    return os.getpid()


def prepare_sets(domains, settings, proxy_from, stand_in_dir):
    """Generate or find each domain's set; returns (stand-ins, seconds per domain, kinds)."""
    stand_ins, seconds, kinds = {}, {}, {}
    for domain in domains:
        start = time.perf_counter()
        path = cache_path(domain, settings.query_set_size, seed=settings.seed)
        from dempref.domains import make

        model = make(domain)
        real = path.is_file() and is_valid_set(
            QuerySet.load(path), model, settings.query_set_size, seed=settings.seed
        )
        model.close()
        if real or domain in FAST_TO_GENERATE:
            size, seed = settings.query_set_size, settings.seed
            cached_query_set(domain, size, seed=seed, jobs=settings.jobs)
            kinds[domain] = "generated set"
        else:
            base = cached_query_set(domain, proxy_from, seed=settings.seed, jobs=settings.jobs)
            stand_in = QuerySet.from_features(
                base.trajectory_features, max_pairs=settings.query_set_size, rng=settings.seed
            )
            out = Path(stand_in_dir) / f"{domain}.npz"
            stand_in.save(out)
            stand_ins[domain] = str(out)
            kinds[domain] = f"stand-in: pairs of {2 * proxy_from:,} trajectories"
        seconds[domain] = time.perf_counter() - start
    return stand_ins, seconds, kinds


def hours(seconds):
    return f"{seconds / 3600:.2f} h ({seconds / 60:.0f} min)"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", default="ig-vs-vr")
    parser.add_argument("--per-group", type=int, default=1, help="runs per (domain, variant)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (cores used)")
    parser.add_argument("--domains", default=None, help="comma-separated (default the sweep's)")
    parser.add_argument("--proxy-from", type=int, default=2000, metavar="N")
    parser.add_argument("--ray-cores", type=int, default=32)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    if not (1 <= args.per_group <= 100 and 1 <= args.jobs <= 64):
        raise SystemExit("--per-group must be 1..100 and --jobs 1..64")

    module = get(args.experiment)
    domains = tuple(args.domains.split(",")) if args.domains else None
    settings = Settings(domains=domains, jobs=args.jobs).paper_scale(
        getattr(module, "PAPER_RUNS", 100)
    )
    specs = plan(module, settings)
    groups = defaultdict(list)
    for spec in specs:
        groups[spec.domain, spec.variant].append(spec)
    sample = [spec for runs in groups.values() for spec in runs[: args.per_group]]
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        stand_ins, generation, kinds = prepare_sets(
            dict.fromkeys(s.domain for s in specs), settings, args.proxy_from, tmp
        )
        context = multiprocessing.get_context("spawn")
        started = time.perf_counter()
        with ProcessPoolExecutor(
            args.jobs, mp_context=context, initializer=_use_stand_ins, initargs=(stand_ins,)
        ) as pool:
            list(pool.map(_ready, range(args.jobs)))
            startup = time.perf_counter() - started
            begin = time.perf_counter()
            futures = [pool.submit(_timed_run, module.NAME, s, settings) for s in sample]
            measured = [f.result() for f in as_completed(futures)]
            sample_wall = time.perf_counter() - begin
    load_after = os.getloadavg()[0]

    per_group = defaultdict(list)
    for spec, wall, cpu, n_queries in measured:
        per_group[spec.domain, spec.variant].append((wall, cpu, n_queries))
    lines = [
        f"{args.experiment} --paper-scale: {len(specs):,} runs, "
        f"{sum(s.n_queries for s in specs):,} queries, sets of {settings.query_set_size:,}",
        f"measured {len(sample)} runs ({args.per_group} per domain and variant) in "
        f"{sample_wall:.1f} s with {args.jobs} workers; load average {load_before:.1f} "
        f"before, {load_after:.1f} after",
        "",
        "| domain | variant | set | runs | s per run (wall) | s per run (CPU) "
        "| s per query (wall) |",
        "|---|---|---|---|---|---|---|",
    ]
    wall_total = cpu_total = 0.0
    for (domain, variant), runs in groups.items():
        measured_runs = per_group[domain, variant]
        walls, cpus, queries = (np.array(v, dtype=float) for v in zip(*measured_runs, strict=True))
        wall_total += len(runs) * walls.mean()
        cpu_total += len(runs) * cpus.mean()
        lines.append(
            f"| {domain} | {variant} | {kinds[domain]} | {len(runs)} | {walls.mean():.2f} | "
            f"{cpus.mean():.2f} | {walls.sum() / queries.sum():.3f} |"
        )
    cores = min(args.jobs, os.cpu_count() or 1)
    here_wall = wall_total / args.jobs + startup
    here_cpu = cpu_total / cores + startup
    ray = cpu_total / args.ray_cores + startup
    lines += [
        "",
        "query-set generation (excluded): "
        + ", ".join(f"{d} {s:.1f} s" for d, s in generation.items()),
        f"worker start-up (imports, sets, kernels), once per worker: {startup:.1f} s",
        f"projected on {cores} cores, from wall time: {hours(here_wall)}",
        f"projected on {cores} cores, from CPU time: {hours(here_cpu)}",
        f"projected on Ray, {args.ray_cores} cores (CPU time over the cores): {hours(ray)}",
    ]
    print("\n".join(lines))
    if args.json:
        Path(args.json).write_text(
            json.dumps(
                {
                    "runs": len(specs),
                    "sample": len(sample),
                    "sample_wall_seconds": sample_wall,
                    "startup_seconds": startup,
                    "projected_wall_seconds": here_wall,
                    "projected_cpu_seconds": here_cpu,
                    "projected_ray_seconds": ray,
                    "ray_cores": args.ray_cores,
                    "generation_seconds": generation,
                    "sets": kinds,
                    "load_before": load_before,
                    "load_after": load_after,
                },
                indent=2,
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
