"""``dempref simulate``: a simulated user teaches the learner; prints a summary."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from dempref.cli._common import (
    add_domain_features_argument,
    check_output_file,
    domain_key,
    progress,
    user_beta,
    write_json,
)
from dempref.cli._names import DEFAULT_MAX_TUPLES, DEMO_SOURCES
from dempref.cli._spec_flags import add_deprecated_alias, add_spec_arguments, spec_from_args
from dempref.errors import InputError
from dempref.ranges import ranged, ranged_list
from dempref.rewards import DEFAULT_REWARD

if TYPE_CHECKING:
    from dempref.queries.sets import QuerySet
    from dempref.simulation import SimulationConfig, SimulationResult

NAME = "simulate"
HELP = "simulate a user answering queries and report how well the reward is learned"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_argument_group("query set")
    source.add_argument(
        "--features",
        metavar="FILE.npz",
        help="query set: 'features' (N, d) whose pairs are the queries, or 'queries' (n, K, d)",
    )
    source.add_argument(
        "--domain", metavar="NAME", help="a domain whose generated query set is used (cached)"
    )
    add_domain_features_argument(source)
    source.add_argument(
        "--query-set",
        metavar="FILE.npz",
        help="with --domain: a query-set file instead of the cached generated set",
    )
    source.add_argument(
        "--query-set-size",
        type=ranged("query_set_size"),
        default=100_000,
        metavar="Q",
        help="with --domain: queries of the generated set (default 100,000)",
    )
    source.add_argument(
        "--query-set-seed",
        type=ranged("seed"),
        default=0,
        metavar="S",
        help="seed of the generated set",
    )
    source.add_argument(
        "--jobs",
        type=ranged("jobs"),
        default=None,
        metavar="J",
        help="processes generating the set",
    )
    source.add_argument(
        "--demo-source",
        choices=DEMO_SOURCES,
        default="optimize",
        help="with --domain: demonstrations by trajectory optimization under the true weights "
        "(default), the best trajectories of the set, or the authors' procedures (with "
        "--domain-features paper: Driver's planner, Lunar Lander's search, Fetch's "
        "recorded demonstration by its features)",
    )
    source.add_argument(
        "--k",
        type=ranged("options"),
        default=None,
        metavar="K",
        help="options per query; with K > 2, K-tuples of distinct trajectories of the set "
        "(strict: best of K; rank: full ranking)",
    )
    source.add_argument(
        "--tuples",
        type=ranged("tuples"),
        default=DEFAULT_MAX_TUPLES,
        metavar="N",
        help=f"with --k > 2: number of K-tuples drawn (default {DEFAULT_MAX_TUPLES})",
    )
    budget = parser.add_argument(
        "--max-queries",
        type=ranged("queries"),
        default=20,
        metavar="N",
        help="the question budget: queries asked at most (default 20)",
    )
    add_deprecated_alias(parser, "--queries", budget)
    parser.add_argument(
        "--demos",
        type=ranged("demos"),
        default=0,
        metavar="L",
        help="demonstrations: the user's L best trajectories of the set",
    )
    parser.add_argument("--seed", type=ranged("seed"), default=0, metavar="S")
    parser.add_argument(
        "--user-beta",
        type=user_beta,
        default=None,
        metavar="B",
        help="rationality of the simulated user's answers: a number >= 0, or inf for a user "
        "who always picks the better option (default: --beta)",
    )
    add_spec_arguments(parser)
    parser.add_argument(
        "--true-weights",
        type=ranged_list("weight"),
        default=None,
        metavar="w1,w2,...",
        help="the simulated user's weights (default: random on the sphere)",
    )
    parser.add_argument("--json", metavar="OUT.json", help="write the full result as JSON")
    parser.add_argument(
        "--data-out",
        metavar="OUT.jsonl",
        help="write the demonstrations, queries and answers as a dataset (for dempref learn)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from dempref.datasets import write_dataset
    from dempref.simulation import SimulationResult, simulate_iter

    check_output_file("--json", args.json)
    check_output_file("--data-out", args.data_out)
    config = config_from_args(args)
    reward = config.learner.reward_class()
    if args.data_out and not reward.linear_in_features:
        raise InputError(
            f"--data-out writes the belief's trajectory features, and {reward.title}'s "
            "belief holds other features; drop --data-out or use --reward linear."
        )
    query_set = load_query_set(args)
    key = domain_key(args.domain, args.domain_features) if args.domain else None
    if args.demo_source == "authors" and config.n_demos:
        from dempref.domains import domain_class

        if key is None or domain_class(key).authors_demos is None:
            raise InputError(
                "--demo-source authors needs --domain driver, lunar_lander or fetch with "
                "--domain-features paper (the authors' demonstrations are defined in their "
                "feature map)."
            )
        print("demonstrations: " + domain_class(key).authors_demo_note)
    bar = progress(config.n_queries, "querying", disable=args.quiet)
    result: SimulationResult | None = None
    with bar:
        for item in simulate_iter(
            query_set,
            config,
            seed=args.seed,
            domain=key,
            demo_source=args.demo_source,
        ):
            if isinstance(item, SimulationResult):
                result = item
            else:
                bar.update(1)
                if item.alignment is not None:
                    bar.set_postfix(alignment=f"{item.alignment:.3f}")
    assert result is not None  # simulate_iter always ends with the result
    print(summary(result, config))
    if args.json:
        write_json(args.json, result.to_json())
    if args.data_out:
        write_dataset(args.data_out, result.to_dataset(feature_names=query_set.names))
    return 0


def config_from_args(args: argparse.Namespace) -> SimulationConfig:
    """The :class:`SimulationConfig` the options describe."""
    from dempref.simulation import SimulationConfig

    return SimulationConfig(
        learner=spec_from_args(args),
        n_queries=args.max_queries,
        n_demos=args.demos,
        true_weights=args.true_weights,
        user_beta=args.user_beta,
    )


def load_query_set(args: argparse.Namespace) -> QuerySet:
    """The query set the options name, with ``--k`` options per query."""
    from dempref.queries.tuples import tuple_query_set

    query_set = _base_query_set(args)
    k = args.k
    if k is None or k == query_set.n_options:
        return query_set
    if k < 2:
        raise InputError(f"--k must be at least 2 options per query; got {k}.")
    trajectories = query_set.trajectory_features
    built, _ = tuple_query_set(
        trajectories, k, n_tuples=args.tuples, names=query_set.names, rng=args.seed
    )
    return built


def _base_query_set(args: argparse.Namespace) -> QuerySet:
    from dempref.queries.sets import QuerySet

    if bool(args.features) == bool(args.domain):
        raise InputError("give a query set with --features FILE.npz, or a domain with --domain")
    if args.features:
        if args.domain_features != "default":
            raise InputError("--domain-features applies to --domain, not to --features FILE.npz.")
        return QuerySet.load(args.features, rng=args.seed)
    from dempref.domains import names

    if args.domain not in names():
        raise InputError(f"unknown domain {args.domain!r}; expected one of {', '.join(names())}.")
    key = domain_key(args.domain, args.domain_features)
    if args.query_set:
        return QuerySet.load(args.query_set, rng=args.seed)
    from dempref.queries.generation import cached_query_set

    with progress(1, f"query set {args.domain}", disable=args.quiet, unit="chunk") as bar:

        def on_chunk(done: int, total: int) -> None:
            bar.total = total
            bar.n = done
            bar.refresh()

        return cached_query_set(
            key,
            args.query_set_size,
            seed=args.query_set_seed,
            jobs=args.jobs,
            on_chunk=on_chunk,
        )


def summary(result: SimulationResult, config: SimulationConfig) -> str:
    """A few human-readable lines about a run."""
    lines = [
        f"asked {result.queries_asked} {config.learner.choice} queries by "
        f"{config.learner.acquisition}"
        + (f", {config.learner.reward} reward" if config.learner.reward != DEFAULT_REWARD else "")
        + (" (stopped early: no query was worth its cost)" if result.stopped_early else ""),
        f"alignment: {result.alignment[0]:.3f} before any query -> {result.alignment[-1]:.3f}",
        "true weights: " + ", ".join(f"{w:+.3f}" for w in result.true_weights),
        "estimate:     " + ", ".join(f"{w:+.3f}" for w in result.estimate),
        f"wrong answers: {result.wrong_answers}, About Equal: {result.about_equal}",
    ]
    if result.seconds_per_query:
        mean = sum(result.seconds_per_query) / len(result.seconds_per_query)
        lines.append(f"seconds per query: {mean:.3f} (select + update)")
    return "\n".join(lines)
