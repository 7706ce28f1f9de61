"""How long `dempref ... --help` takes, for every subcommand, next to what it would cost to
load the engine first.

Each row runs the command in a fresh interpreter ``--repeat`` times (best and median
wall time), next to two references measured the same way in the same run:
- ``python -c pass``: the interpreter's own start, the floor;
- the eager start: the same interpreter importing what the command runs on
  (``dempref.simulation`` for ``simulate``, ...) before it parses, which is what
  ``--help`` cost while the commands imported the library at the top.

Usage:
    python benchmarks/cli_help.py [--repeat 5] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

# What each command runs on: importing it is the engine's start-up cost.
ENGINE = {
    "": "dempref.simulation",
    "ask": "dempref.app.sessions",
    "bench": "dempref.bench.compare",
    "experiment": "dempref.experiments.runner",
    "learn": "dempref.datasets, dempref.learned, dempref.learner_spec",
    "render": "dempref.util.media",
    "results": "dempref.experiments.claims",
    "sample-queries": "dempref.queries.generation",
    "serve": "dempref.app.server",
    "simulate": "dempref.simulation",
}


def wall(argv: list[str], repeat: int) -> list[float]:
    """Wall seconds of ``repeat`` runs of ``argv`` (output discarded)."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
        times.append(time.perf_counter() - start)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    python = sys.executable
    floor = wall([python, "-c", "pass"], args.repeat)
    rows = []
    print(f"load average at the start: {os.getloadavg()[0]:.2f}")
    print(f"python -c pass: best {min(floor):.3f} s, median {statistics.median(floor):.3f} s\n")
    print("| command | --help best | median | eager start best | eager / lazy |")
    print("|---|---|---|---|---|")
    for command, engine in ENGINE.items():
        argv = [python, "-m", "dempref", *([command] if command else []), "--help"]
        lazy = wall(argv, args.repeat)
        eager_code = f"import {engine}; from dempref.cli import main; main({argv[3:]!r})"
        eager = wall([python, "-c", eager_code], args.repeat)
        row = {
            "command": f"dempref {command} --help".replace("  ", " "),
            "best": min(lazy),
            "median": statistics.median(lazy),
            "eager_best": min(eager),
            "ratio": min(eager) / min(lazy),
        }
        rows.append(row)
        print(
            f"| {row['command']} | {row['best']:.3f} s | {row['median']:.3f} s | "
            f"{row['eager_best']:.3f} s | {row['ratio']:.1f}x |"
        )
    print(f"\nload average at the end: {os.getloadavg()[0]:.2f}")
    worst = max(row["best"] for row in rows)
    print(f"slowest --help (best of {args.repeat}): {worst:.3f} s")
    if args.json:
        with open(args.json, "w") as out:
            json.dump({"floor": min(floor), "rows": rows}, out, indent=2)


if __name__ == "__main__":
    main()
