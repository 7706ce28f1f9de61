"""``dempref experiment NAME``: reproduce an experiment of the paper."""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from dempref.cli._common import check_output_dir, check_ray_address, progress, user_beta
from dempref.cli._names import (
    BACKENDS,
    DEFAULT_BETA,
    FEATURE_MAPS,
    PROTOCOLS,
    describe_beta_demo,
)
from dempref.cli._spec_flags import add_deprecated_alias, add_spec_arguments, spec_settings
from dempref.errors import InputError
from dempref.experiments import EXPERIMENTS, get
from dempref.ranges import ranged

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
        "--protocol",
        choices=(*PROTOCOLS, "all", "custom"),
        default=None,
        help="authors (what the authors' code did), paper (what the paper says), ours (our "
        "stronger learners), all of them (default, each into OUT/PROTOCOL), or custom: your "
        "own settings from the flags below (the default when a model flag such as --beta is "
        "given)",
    )
    parser.add_argument(
        "--runs",
        type=ranged("runs"),
        default=None,
        metavar="R",
        help="simulated users per variant (default: the protocol's or the experiment's)",
    )
    budget = parser.add_argument(
        "--max-queries",
        dest="queries",
        type=ranged("queries"),
        default=None,
        metavar="N",
        help="the question budget: queries per run at most (default: the protocol's or the "
        "experiment's)",
    )
    add_deprecated_alias(parser, "--queries", budget)
    parser.add_argument(
        "--query-set-size",
        type=ranged("query_set_size"),
        default=None,
        metavar="Q",
        help="queries in each domain's set (default: the protocol's; 20,000 for a custom sweep)",
    )
    add_spec_arguments(
        parser,
        ("reward", "n_samples"),
        defaults={
            "reward": "linear; an experiment with a variant it cannot take is refused "
            "before it runs"
        },
    )
    model = parser.add_argument_group(
        "model (fixed by a protocol; giving one makes a custom sweep)",
    )
    model.add_argument(
        "--domain-features",
        choices=FEATURE_MAPS,
        default=None,
        help="the domains' feature maps: ours (default) or the authors' code's (paper; "
        "driver, lunar_lander, fetch and lds have one, see docs/domains.md)",
    )
    model.add_argument(
        "--user-beta",
        type=user_beta,
        default=None,
        metavar="B",
        help="the simulated users' rationality: a number >= 0, or inf for users who always "
        "pick the better option (default: --beta)",
    )
    add_spec_arguments(
        parser,
        ("beta", "demo_likelihood", "beta_demo"),
        group=model,
        defaults={
            "beta": f"{DEFAULT_BETA:g}; also the simulated users' unless --user-beta is given",
            "demo_likelihood": "normalized, for learners whose variant sets none",
            "beta_demo": "for learners whose variant sets none, the likelihood's: "
            + describe_beta_demo(),
        },
    )
    parser.add_argument("--seed", type=ranged("seed"), default=0, metavar="S")
    parser.add_argument(
        "--jobs",
        type=ranged("jobs"),
        default=None,
        metavar="J",
        help="worker processes (default: all cores)",
    )
    parser.add_argument("--backend", choices=BACKENDS, default="local")
    parser.add_argument("--address", default=None, help="address of an existing Ray cluster")
    parser.add_argument(
        "--paper-scale",
        action="store_true",
        help="the paper's scale: each protocol's paper runs (100 users; 8 for the authors' "
        "demonstrations runs) and 500,000-query sets where they fit (each report says)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


MODEL_FLAGS = {
    "beta": "--beta",
    "domain_features": "--domain-features",
    "user_beta": "--user-beta",
    "demo_likelihood": "--demo-likelihood",
    "beta_demo": "--beta-demo",
}
"""The model settings a protocol fixes, by their flags."""
SCALE_FLAGS = ("runs", "queries", "query_set_size")
SETTINGS_OF = {"reward": "reward", "n_samples": "samples"}
"""The spec's fields a sweep takes whatever its protocol, by their names in its settings
(the model's, :data:`MODEL_FLAGS`, have the spec's names)."""


def run(args: argparse.Namespace) -> int:
    from dempref.experiments.protocols import protocols_of
    from dempref.experiments.spec import Settings

    given_model = [k for k in MODEL_FLAGS if getattr(args, k) is not None]
    given_scale = frozenset(k for k in SCALE_FLAGS if getattr(args, k) is not None)
    if args.protocol not in (None, "custom") and given_model:
        flags = ", ".join(MODEL_FLAGS[k] for k in given_model)
        raise InputError(
            f"--protocol {args.protocol} fixes the model; drop {flags}, or use --protocol custom."
        )
    base = Settings(
        runs=args.runs,
        queries=args.queries,
        **{SETTINGS_OF[k]: v for k, v in spec_settings(args).items() if k in SETTINGS_OF},
        seed=args.seed,
        domains=args.domains,
        jobs=args.jobs,
        backend=args.backend,
        address=args.address,
        **{k: getattr(args, k) for k in given_model},
        **({"query_set_size": args.query_set_size} if args.query_set_size else {}),
    )
    names = list(EXPERIMENTS) if args.name == "all" else [args.name]
    check_output_dir("--out", args.out)
    if args.backend == "ray":
        check_ray_address("--address", args.address)
    out = Path(args.out)
    for name in names:
        module = get(name)
        target = out / name if len(names) > 1 else out
        declared = protocols_of(module)
        wanted = args.protocol or ("custom" if given_model or not declared else "all")
        if wanted == "custom":
            chosen = base
            if args.paper_scale:
                chosen = base.paper_scale(getattr(module, "PAPER_RUNS", 100))
                if args.runs:
                    chosen = replace(chosen, runs=args.runs)
            _run(name, chosen, target, args.quiet)
            continue
        if wanted != "all" and wanted not in declared:
            raise InputError(
                f"experiment {name!r} has no {wanted!r} protocol; it has "
                f"{', '.join(declared) or 'none'} (or run --protocol custom)."
            )
        for protocol_name in declared if wanted == "all" else [wanted]:
            protocol = declared[protocol_name]
            folder = target / protocol_name
            if protocol.unavailable or protocol.same_as:
                from dempref.experiments.runner import write_unavailable

                report = write_unavailable(module, protocol, folder)
                print(f"{name} ({protocol_name}): not run on its own, {report}", file=sys.stdout)
                continue
            chosen = protocol.apply(base, explicit=given_scale, paper_scale=args.paper_scale)
            _run(name, chosen, folder, args.quiet, label=f"{name} ({protocol_name})")
    return 0


def _run(name: str, settings: Any, target: Path, quiet: bool, label: str = "") -> None:
    """Run one sweep (``settings``: its :class:`~dempref.experiments.spec.Settings`)."""
    from dempref.cli._common import ray_errors
    from dempref.experiments.runner import run_experiment

    label = label or name
    start = time.perf_counter()
    with progress(1, label, disable=quiet, unit="run") as bar:

        def on_progress(done: int, total: int) -> None:
            bar.total = total
            bar.n = done
            bar.refresh()

        connecting = ray_errors("--address", settings.address)
        with connecting if settings.backend == "ray" else contextlib.nullcontext():
            paths = run_experiment(name, settings, target, on_progress)
    print(f"{label}: {paths['report']} ({time.perf_counter() - start:.0f} s)", file=sys.stdout)
