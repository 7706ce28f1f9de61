"""Load test of the web app: many people answering questions at once.

Starts ``dempref serve`` on 127.0.0.1 itself (a free port, a temporary
database), runs ``--sessions`` concurrent sessions on Driver that each answer
``--answers`` questions, then counts the answers in the database (none lost,
none duplicated) and prints latency percentiles. Bounded in count and time:
the whole run stops after ``--timeout`` seconds.

    python benchmarks/load_app.py                       # 50 sessions x 10 answers, 100,000 queries
    python benchmarks/load_app.py --think 5             # with 5 s of "watching" per question
    python benchmarks/load_app.py --think 5 --sweep     # and the most sessions keeping p95 <= 1 s
    python benchmarks/load_app.py --workers 2           # two server processes on the database

A 409 that is not "already answered" (an answer refused for no fault of the
client) is counted as ``spurious_409``; a run passes with none.

Latencies: ``query`` is GET /query (the next question, already chosen),
``answer`` is POST /answers (stores the answer, updates the belief, chooses the
next question), ``next`` is their sum: from sending an answer to holding the
next question.

``--sweep`` then looks for the largest number of sessions whose ``next`` p95
stays within ``--target`` seconds with nothing lost or duplicated, each
count on a fresh server: doubling from ``--sessions`` until a count fails or
``--sweep-max`` is reached, then halving the bracket; at most
``--sweep-runs`` runs in all, so the sweep is bounded in time.

The runs and the sweep are :mod:`dempref.app.capacity`'s, which
``dempref serve --capacity`` runs too.
"""

import argparse
import json
import sys
from pathlib import Path

from dempref.app.capacity import run_load, sweep


def serve_args(args):
    """The options of each fresh ``dempref serve``."""
    extra = []
    if args.selection_threads:
        extra += ["--selection-threads", str(args.selection_threads)]
    if args.workers > 1:
        extra += ["--workers", str(args.workers)]
    if args.no_prerender:
        extra += ["--no-prerender"]
    return tuple(extra)


def measure(args, n_sessions):
    print(f"{n_sessions} sessions on a fresh server ({args.queries} Driver queries)", flush=True)
    return run_load(
        n_sessions,
        answers=args.answers,
        think=args.think,
        queries=args.queries,
        cache_dir=args.cache_dir,
        timeout=args.timeout,
        serve_args=serve_args(args),
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=50)
    parser.add_argument("--answers", type=int, default=10)
    parser.add_argument("--queries", type=int, default=100_000)
    parser.add_argument("--think", type=float, default=0.0, help="mean seconds per question")
    parser.add_argument("--timeout", type=float, default=900.0, help="bound on one run (s)")
    parser.add_argument("--cache-dir", default=None, help="query-set cache (default dempref's)")
    parser.add_argument(
        "--selection-threads", type=int, default=None, help="passed to dempref serve"
    )
    parser.add_argument("--workers", type=int, default=1, help="server processes (dempref serve)")
    parser.add_argument(
        "--no-prerender", action="store_true", help="serve without work ahead of time"
    )
    parser.add_argument("--sweep", action="store_true", help="find the most sessions that pass")
    parser.add_argument("--target", type=float, default=1.0, help="p95 of next, seconds")
    parser.add_argument("--sweep-max", type=int, default=400, help="most sessions tried")
    parser.add_argument("--sweep-runs", type=int, default=6, help="most runs in the sweep")
    parser.add_argument("--json", default=None, help="write the summaries here")
    args = parser.parse_args()
    if not (1 <= args.sessions <= 400 and 1 <= args.answers <= 100):
        raise SystemExit("--sessions must be 1..400 and --answers 1..100")
    if not (1 <= args.sweep_max <= 400 and 1 <= args.sweep_runs <= 12):
        raise SystemExit("--sweep-max must be 1..400 and --sweep-runs 1..12")

    summary = measure(args, args.sessions)
    print(json.dumps(summary, indent=2), flush=True)
    ok = summary["lost"] == summary["duplicated"] == summary["unexpected"] == 0
    ok = ok and summary["spurious_409"] == 0
    report = {"run": summary}
    if args.sweep:
        runs = {args.sessions: summary}

        def again(n):
            if n not in runs:
                runs[n] = measure(args, n)
                print(json.dumps(runs[n]), flush=True)
            return runs[n]

        good, bad, tried = sweep(
            again,
            args.sessions,
            target=args.target,
            max_sessions=args.sweep_max,
            max_runs=args.sweep_runs,
        )
        report.update(largest_passing=good, smallest_failing=bad, sweep=list(tried.values()))
        bound = f"{bad} failed" if bad is not None else f"none failed up to {args.sweep_max}"
        print(
            f"largest number of sessions with next p95 <= {args.target} s and nothing lost: "
            f"{good} ({bound}; {len(tried)} runs, think {args.think} s)"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
