"""``dempref sample-queries``: generate a domain's random query set and write it to a file."""

from __future__ import annotations

import argparse
import time
from contextlib import nullcontext
from pathlib import Path
from typing import TYPE_CHECKING

from dempref.cli._common import (
    add_domain_features_argument,
    check_output_file,
    check_ray_address,
    domain_key,
    progress,
    ray_errors,
)
from dempref.cli._names import BACKENDS, DEFAULT_CHUNK_SIZE, DOMAINS
from dempref.errors import InputError
from dempref.ranges import ranged

if TYPE_CHECKING:
    from dempref.queries.sets import QuerySet

NAME = "sample-queries"
HELP = "generate random two-option queries of a domain (features precomputed) into an .npz file"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--domain", required=True, metavar="NAME", help="one of " + ", ".join(DOMAINS)
    )
    add_domain_features_argument(parser)
    parser.add_argument(
        "-n",
        type=ranged("query_set_size"),
        required=True,
        metavar="N",
        help="number of queries, e.g. 500000",
    )
    parser.add_argument(
        "--seed", type=ranged("seed"), default=0, metavar="S", help="seed (default 0)"
    )
    parser.add_argument(
        "--out",
        required=True,
        metavar="FILE.npz",
        help="output: 'queries' (n, 2, d), 'params' (n, 2, p), 'names' and 'meta_*'",
    )
    parser.add_argument(
        "--jobs",
        type=ranged("jobs"),
        default=None,
        metavar="J",
        help="worker processes or concurrent Ray tasks (default: all CPUs); "
        "the output does not depend on it",
    )
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local process pool (default) or Ray (pip install 'dempref[ray]')",
    )
    parser.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="address of a running Ray cluster (with --backend ray; default: a local Ray)",
    )
    parser.add_argument(
        "--chunk-size",
        type=ranged("chunk_size"),
        default=DEFAULT_CHUNK_SIZE,
        metavar="C",
        help=f"queries per chunk (default {DEFAULT_CHUNK_SIZE:,}); another size gives another set",
    )
    parser.add_argument(
        "--work-dir",
        default=None,
        metavar="DIR",
        help="finished chunks, so that an interrupted run resumes (default: OUT.parts/); "
        "removed when the file is written",
    )
    parser.add_argument(
        "--compress",
        action="store_true",
        help="deflate the file (random features shrink only about 5%%, and it takes longer)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from dempref.queries.generation import (
        ChunkDone,
        iter_generation,
        remove_work_dir,
        save_query_set,
    )

    check_output_file("--out", args.out)
    key = domain_key(args.domain, args.domain_features)
    out = Path(args.out)
    work_dir = Path(args.work_dir) if args.work_dir else out.with_name(out.name + ".parts")
    if work_dir.exists() and not work_dir.is_dir():
        option = "--work-dir" if args.work_dir else "--out (its OUT.parts folder)"
        raise InputError(f"{option} {str(work_dir)!r} is a file; give a folder.")
    if args.backend == "ray":
        check_ray_address("--address", args.address)
    start = time.perf_counter()
    query_set: QuerySet | None = None
    n_done = n_resumed = 0
    connecting = ray_errors("--address", args.address) if args.backend == "ray" else nullcontext()
    with connecting, progress(args.n, f"sampling {key} queries", disable=args.quiet) as bar:
        for item in iter_generation(
            key,
            args.n,
            seed=args.seed,
            jobs=args.jobs,
            backend=args.backend,
            chunk_size=args.chunk_size,
            work_dir=work_dir,
            address=args.address,
        ):
            if isinstance(item, ChunkDone):
                n_resumed += (item.n_done - n_done) if item.resumed else 0
                bar.update(item.n_done - n_done)
                n_done = item.n_done
            else:
                query_set = item
    assert query_set is not None  # iter_generation always ends with the set
    save_query_set(query_set, out, compress=args.compress)
    remove_work_dir(work_dir)
    print(summary(query_set, out, time.perf_counter() - start, n_resumed))
    return 0


def summary(query_set: QuerySet, out: Path, seconds: float, n_resumed: int) -> str:
    """One line: what was written, how long it took."""
    n = query_set.n_queries
    resumed = f", {n_resumed:,} resumed from earlier chunks" if n_resumed else ""
    return (
        f"wrote {n:,} {query_set.metadata['domain']} queries (d = {query_set.d}) to {out} "
        f"in {seconds:.1f} s ({n / max(seconds, 1e-9):,.0f} queries/s{resumed})"
    )
