"""``dempref serve``: the web app where a person teaches the robot."""

from __future__ import annotations

import argparse
import sys

from dempref.errors import DependencyNotInstalled

NAME = "serve"
HELP = "run the web app: demonstrations and preference questions in the browser"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    parser.add_argument(
        "--db",
        default="dempref.sqlite",
        metavar="PATH",
        help="SQLite file (default: ./dempref.sqlite)",
    )
    parser.add_argument("--domain", default="driver", help="domain proposed on the start page")
    parser.add_argument(
        "--queries",
        type=int,
        default=100_000,
        metavar="N",
        help="candidate queries generated per domain for new sessions (default 100000)",
    )
    parser.add_argument(
        "--sim-queries",
        type=int,
        default=2000,
        metavar="N",
        help="at most this many for simulator domains (tosser, fetch, lunar_lander; default 2000)",
    )
    parser.add_argument("--query-seed", type=int, default=0, metavar="S", help="seed of the sets")
    parser.add_argument("--cache-dir", default=None, help="cache of generated query sets")
    parser.add_argument(
        "--no-prerender",
        action="store_true",
        help="render animations only when asked for, not as soon as a query is chosen",
    )
    parser.add_argument(
        "--compute-threads",
        type=int,
        default=None,
        metavar="N",
        help="heavy requests (belief updates, query search, rendering) run at once "
        "(default: the number of CPUs)",
    )
    parser.add_argument(
        "--selection-threads",
        type=int,
        default=None,
        metavar="N",
        help="threads one query selection may use (default: the number of CPUs, at most 4)",
    )
    parser.add_argument("--log-level", default="warning", help="uvicorn log level")


KEEP_ALIVE_SECONDS = 75
"""Idle seconds before the server closes a connection. A person watches a question for
several seconds before answering; with uvicorn's default of 5 s the connection would
often close just as the answer is sent on it."""


def run(args: argparse.Namespace) -> int:
    try:
        import uvicorn
    except ImportError:
        raise DependencyNotInstalled("uvicorn", "app") from None
    from dempref.app.server import create_app

    app = create_app(
        args.db,
        n_queries=args.queries,
        sim_queries=args.sim_queries,
        query_seed=args.query_seed,
        cache_dir=args.cache_dir,
        prerender=not args.no_prerender,
        default_domain=args.domain,
        compute_threads=args.compute_threads,
        selection_threads=args.selection_threads,
    )
    if args.domain not in app.state.manager.domains:
        print(f"dempref serve: error: unknown domain {args.domain!r}", file=sys.stderr)
        return 2
    # Build the default domain's query set now, so the first person does not wait for it.
    manager = app.state.manager
    manager.query_set(manager.check_config({"domain": args.domain}))
    print(f"dempref serve: http://{args.host}:{args.port}/  (database {args.db})", flush=True)
    uvicorn.run(
        app,
        host=args.host,
        port=args.port,
        log_level=args.log_level,
        timeout_keep_alive=KEEP_ALIVE_SECONDS,
    )
    return 0
