"""``dempref experiment NAME``: reproduce an experiment of the paper."""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

from dempref.belief import DEMO_LIKELIHOODS, describe_beta_demo
from dempref.cli._common import check_output_dir, nonnegative_int, positive_int, progress
from dempref.experiments import EXPERIMENTS, get
from dempref.experiments.spec import DEFAULT_BETA, Settings
from dempref.learner_spec import REWARDS
from dempref.parallel import BACKENDS

NAME = "experiment"
HELP = "reproduce an experiment of the paper (results.csv, summary.json, figures, report.md)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "name",
        choices=[*EXPERIMENTS, "all"],
        metavar="NAME",
        help="one of: " + ", ".join(EXPERIMENTS) + ", or all",
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument(
        "--domains",
        type=lambda s: tuple(s.split(",")),
        default=None,
        metavar="D1,D2",
        help="domains (default: the experiment's)",
    )
    parser.add_argument(
        "--runs",
        type=int,
        default=None,
        metavar="R",
        help="simulated users per variant (default: the experiment's, 16 or 30)",
    )
    parser.add_argument(
        "--queries",
        type=int,
        default=None,
        metavar="N",
        help="queries per run (default: the experiment's)",
    )
    parser.add_argument(
        "--query-set-size",
        type=int,
        default=20_000,
        metavar="Q",
        help="queries in each domain's set (default 20,000)",
    )
    parser.add_argument("--samples", type=positive_int, default=100, metavar="M")
    parser.add_argument(
        "--reward",
        choices=REWARDS,
        default="linear",
        help="the learners' reward model: linear (default) or gp (a Gaussian-process "
        "reward with its defaults; an experiment with a variant it cannot take is refused "
        "before it runs)",
    )
    parser.add_argument(
        "--beta",
        type=float,
        default=DEFAULT_BETA,
        metavar="B",
        help=f"rationality of the simulated users, also the learners' model (default "
        f"{DEFAULT_BETA:g}, calibrated against the authors' runs by the calibration experiment)",
    )
    parser.add_argument(
        "--demo-likelihood",
        choices=DEMO_LIKELIHOODS,
        default="normalized",
        help="demonstration likelihood of learners whose variant does not set one "
        "(default normalized)",
    )
    parser.add_argument(
        "--beta-demo",
        type=float,
        default=None,
        metavar="BD",
        help="beta_D of learners whose variant does not set one (default: the likelihood's: "
        + describe_beta_demo()
        + ")",
    )
    parser.add_argument("--seed", type=nonnegative_int, default=0, metavar="S")
    parser.add_argument(
        "--jobs", type=int, default=None, metavar="J", help="worker processes (default: all cores)"
    )
    parser.add_argument("--backend", choices=BACKENDS, default="local")
    parser.add_argument("--address", default=None, help="address of an existing Ray cluster")
    parser.add_argument(
        "--paper-scale",
        action="store_true",
        help="the paper's numbers: 100 runs (30 for demos), 500,000-query sets",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from dempref.experiments.runner import run_experiment

    settings = Settings(
        runs=args.runs,
        queries=args.queries,
        query_set_size=args.query_set_size,
        samples=args.samples,
        beta=args.beta,
        demo_likelihood=args.demo_likelihood,
        beta_demo=args.beta_demo,
        reward=args.reward,
        seed=args.seed,
        domains=args.domains,
        jobs=args.jobs,
        backend=args.backend,
        address=args.address,
    )
    names = list(EXPERIMENTS) if args.name == "all" else [args.name]
    check_output_dir("--out", args.out)
    out = Path(args.out)
    for name in names:
        module = get(name)
        chosen = settings
        if args.paper_scale:
            chosen = settings.paper_scale(getattr(module, "PAPER_RUNS", 100))
            if args.runs:
                chosen = replace(chosen, runs=args.runs)
        target = out / name if len(names) > 1 else out
        start = time.perf_counter()
        with progress(1, name, disable=args.quiet, unit="run") as bar:

            def on_progress(done: int, total: int) -> None:
                bar.total = total
                bar.n = done
                bar.refresh()

            paths = run_experiment(name, chosen, target, on_progress)
        print(f"{name}: {paths['report']} ({time.perf_counter() - start:.0f} s)", file=sys.stdout)
    return 0
