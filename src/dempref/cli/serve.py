"""``dempref serve``: the web app where a person teaches the robot."""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
import threading
import time
from typing import TYPE_CHECKING, Any

from dempref.cli._common import check_database, check_output_dir, database_errors
from dempref.cli._spec_flags import add_deprecated_alias
from dempref.errors import DependencyNotInstalled, InputError
from dempref.ranges import ranged

if TYPE_CHECKING:
    from dempref.app.sessions import SessionManager

NAME = "serve"
HELP = "run the web app: demonstrations and preference questions in the browser"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument("--port", type=ranged("port"), default=8000, help="port (default 8000)")
    parser.add_argument(
        "--db",
        default="dempref.sqlite",
        metavar="PATH",
        help="SQLite file (default: ./dempref.sqlite)",
    )
    parser.add_argument("--domain", default="driver", help="domain proposed on the start page")
    parser.add_argument(
        "--prepare",
        default=None,
        metavar="D1,D2",
        help="start building these domains' query sets at once, in the background (e.g. "
        "driver,fetch), so that their first visitor does not wait; the --domain's set is "
        "always built",
    )
    size = parser.add_argument(
        "--query-set-size",
        dest="queries",
        type=ranged("app_queries"),
        default=100_000,
        metavar="Q",
        help="candidate queries generated per domain for new sessions (default 100000)",
    )
    add_deprecated_alias(parser, "--queries", size)
    parser.add_argument(
        "--sim-queries",
        type=ranged("app_queries"),
        default=2000,
        metavar="N",
        help="at most this many for simulator domains (tosser, fetch, lunar_lander; default 2000)",
    )
    parser.add_argument(
        "--query-seed", type=ranged("seed"), default=0, metavar="S", help="seed of the sets"
    )
    parser.add_argument("--cache-dir", default=None, help="cache of generated query sets")
    parser.add_argument(
        "--no-prerender",
        action="store_true",
        help="render animations only when asked for, not as soon as a query is chosen",
    )
    parser.add_argument(
        "--compute-threads",
        type=ranged("threads"),
        default=None,
        metavar="N",
        help="heavy requests (belief updates, query search, rendering) run at once "
        "(default: the number of CPUs)",
    )
    parser.add_argument(
        "--selection-threads",
        type=ranged("threads"),
        default=None,
        metavar="N",
        help="threads one query selection may use (default: the number of CPUs, at most 4)",
    )
    parser.add_argument(
        "--workers",
        type=ranged("workers"),
        default=1,
        metavar="N",
        help="server processes on the one database (default 1); they behave as one server",
    )
    parser.add_argument(
        "--allowed-host",
        action="append",
        default=[],
        metavar="NAME",
        help="a host name the app answers to besides the bound host and localhost "
        "(repeatable); requests naming any other Host are refused",
    )
    parser.add_argument(
        "--trusted-proxy",
        action="append",
        default=[],
        metavar="ADDR",
        help="address or network of a reverse proxy in front of the server (repeatable): "
        "only its X-Forwarded-For and X-Forwarded-Proto are believed (default: none; the "
        "client is who connects)",
    )
    parser.add_argument("--log-level", default="warning", help="uvicorn log level")
    capacity = parser.add_argument_group(
        "capacity", "measure how many people this host serves at once, instead of serving"
    )
    capacity.add_argument(
        "--capacity",
        action="store_true",
        help="run simulated people against fresh servers on this host (Driver, --query-set-size "
        "candidates) and print how many at once keep the next question within --capacity-target s "
        "for 95 %% of answers, with this host's bench figures; a few minutes",
    )
    capacity.add_argument(
        "--capacity-think",
        type=ranged("think"),
        default=5.0,
        metavar="S",
        help="seconds a person watches (5)",
    )
    capacity.add_argument(
        "--capacity-answers",
        type=ranged("answers"),
        default=8,
        metavar="N",
        help="answers per person and run (8)",
    )
    capacity.add_argument(
        "--capacity-runs",
        type=ranged("runs"),
        default=5,
        metavar="N",
        help="most load runs of the sweep (5)",
    )
    capacity.add_argument(
        "--capacity-target",
        type=ranged("target"),
        default=1.0,
        metavar="S",
        help="p95 of the next question (1 s)",
    )
    capacity.add_argument(
        "--capacity-start",
        type=ranged("people"),
        default=20,
        metavar="N",
        help="people of the first run (20)",
    )


KEEP_ALIVE_SECONDS = 75
"""Idle seconds before the server closes a connection. A person watches a question for
several seconds before answering; with uvicorn's default of 5 s the connection would
often close just as the answer is sent on it."""


_ENVIRONMENT = "DEMPREF_SERVE_SETTINGS"
"""How ``dempref serve --workers N`` hands its settings to the worker processes."""


def _one_blas_thread() -> None:
    """Hold BLAS to one thread in this server process.

    The server's own threads (requests, query search, work ahead of time) already
    use the cores; OpenBLAS's worker threads on top of them made the small matrix
    products of a query search up to 25 times slower on a busy machine (LDS: 2.3 ms
    against 0.09 ms per 1,024 candidates; one selection 0.4-2.3 s instead of 0.2 s).
    """
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1, user_api="blas")


def worker_app() -> Any:
    """The app of one worker process, from the settings the parent put in the environment."""
    from dempref.app.server import create_app

    _one_blas_thread()
    settings = json.loads(os.environ[_ENVIRONMENT])
    settings["allowed_hosts"] = tuple(settings["allowed_hosts"])
    settings["trusted_proxies"] = tuple(settings["trusted_proxies"])
    return create_app(**settings)


def _listen(host: str, port: int) -> socket.socket:
    """A socket bound to ``host:port`` and listening, before the app is even imported:
    a browser that connects meanwhile waits for the first answer instead of being refused."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise InputError(f"cannot listen on {host}:{port} ({exc.strerror or exc}).") from None
    sock.listen(2048)
    sock.set_inheritable(True)
    return sock


def run(args: argparse.Namespace) -> int:
    try:
        import uvicorn
    except ImportError:
        raise DependencyNotInstalled("uvicorn", "app") from None
    from dempref.app.security import check_trusted_proxies

    if args.workers < 1:
        raise InputError(f"--workers must be at least 1; got {args.workers}.")
    check_trusted_proxies(args.trusted_proxy)
    if args.capacity:
        return _capacity(args)
    check_database("--db", args.db)
    if args.cache_dir is not None:
        check_output_dir("--cache-dir", args.cache_dir)
    sock = _listen(args.host, args.port)
    try:
        return _serve(args, sock, uvicorn)
    finally:
        sock.close()


def _serve(args: argparse.Namespace, sock: socket.socket, uvicorn: Any) -> int:
    from dempref.app.security import check_trusted_proxies
    from dempref.app.server import create_app

    _one_blas_thread()
    wildcard = args.host in ("0.0.0.0", "::", "")
    settings = {
        "db": str(args.db),
        "n_queries": args.queries,
        "sim_queries": args.sim_queries,
        "query_seed": args.query_seed,
        "cache_dir": None if args.cache_dir is None else str(args.cache_dir),
        "prerender": not args.no_prerender,
        "default_domain": args.domain,
        "compute_threads": args.compute_threads,
        "selection_threads": args.selection_threads,
        "allowed_hosts": [*([] if wildcard else [args.host]), *args.allowed_host],
        "trusted_proxies": list(check_trusted_proxies(args.trusted_proxy)),
    }
    with database_errors("--db", args.db):
        app = create_app(
            **{
                **settings,
                "allowed_hosts": tuple(settings["allowed_hosts"]),
                "trusted_proxies": tuple(settings["trusted_proxies"]),
            }
        )
    manager = app.state.manager
    prepare = [args.domain] + [
        name.strip() for name in (args.prepare or "").split(",") if name.strip()
    ]
    unknown = [name for name in prepare if name not in manager.domains]
    if unknown:
        print(
            f"dempref serve: error: unknown domain {unknown[0]!r}; choose from "
            f"{', '.join(manager.domains)}",
            file=sys.stderr,
        )
        return 2
    # Build the query sets in the background, with their progress on stderr: the server
    # answers meanwhile, and a first visitor's page shows the same build's progress.
    # (They are cached on disk, and processes sharing the cache build each set once.)
    threading.Thread(
        target=_prepare_all, args=(manager, list(dict.fromkeys(prepare))), daemon=True
    ).start()
    print(f"dempref serve: http://{args.host}:{args.port}/  (database {args.db})", flush=True)
    options = {
        "log_level": args.log_level,
        "timeout_keep_alive": KEEP_ALIVE_SECONDS,
        "proxy_headers": False,  # the app trusts --trusted-proxy only (uvicorn: 127.0.0.1)
    }
    if args.workers == 1:
        server = uvicorn.Server(uvicorn.Config(app, **options))
        server.run(sockets=[sock])
        return 0
    from uvicorn.supervisors import Multiprocess

    os.environ[_ENVIRONMENT] = json.dumps(settings)
    config = uvicorn.Config(f"{__name__}:worker_app", factory=True, workers=args.workers, **options)
    Multiprocess(config, sockets=[sock]).run()
    manager.close()
    manager.store.close()
    return 0


def _prepare_all(manager: SessionManager, names: list[str]) -> None:
    """Build these domains' query sets one after another (a failure is printed, not raised:
    the server goes on, and the page says why when the domain is chosen)."""
    for name in names:
        try:
            _prepare(manager, name)
        except Exception as exc:  # noqa: BLE001 - reported; the server keeps serving
            print(f"dempref serve: {name} could not be prepared: {exc}", file=sys.stderr)


def _prepare(manager: SessionManager, name: str) -> None:
    """Build one domain's query set, printing its progress to stderr."""
    preparation = manager.prepare({"domain": name})
    shown = -1
    while not preparation.future.done():
        status = preparation.status()
        tenth = int(10 * status["fraction"])
        if status["n_total"] and tenth > shown:
            shown = tenth
            left = status["eta_seconds"]
            eta = "" if left is None else f", about {left:.0f} s left"
            print(
                f"dempref serve: preparing {name}: {status['n_done']}/{status['n_total']} "
                f"queries{eta}",
                file=sys.stderr,
                flush=True,
            )
        time.sleep(0.2)
    preparation.future.result()  # raises what the build raised
    print(
        f"dempref serve: {name} ready ({preparation.status()['elapsed']:.1f} s)",
        file=sys.stderr,
        flush=True,
    )


def _capacity(args: argparse.Namespace) -> int:
    """``--capacity``: this host's bench figures, then a bounded sweep of load runs."""
    from dempref.app.capacity import run_load, sweep
    from dempref.bench import compare as bench
    from dempref.cli._common import progress

    counts = {
        "--capacity-answers": args.capacity_answers,
        "--capacity-runs": args.capacity_runs,
        "--capacity-start": args.capacity_start,
    }
    for name, value in counts.items():
        if value < 1:
            raise InputError(f"{name} must be at least 1; got {value}.")
    if not (args.capacity_think >= 0 and args.capacity_target > 0):
        raise InputError("--capacity-think must be >= 0 and --target > 0 seconds.")
    print(
        f"dempref serve --capacity: people at once on this host ({os.cpu_count()} CPUs), "
        f"Driver with {args.queries:,} candidate questions, each person watching a question "
        f"{args.capacity_think:g} s on average; at most {args.capacity_runs} runs of "
        f"{args.capacity_answers} answers each on fresh servers.",
        file=sys.stderr,
        flush=True,
    )
    bar = progress(args.capacity_runs + 1, "capacity", unit="run")
    try:
        bar.set_description("capacity: this host's bench figures")
        weak = next(c for c in bench.SELECTION_CASES if c.label == "information weak")
        selection = bench.bench_selection(100_000, reference=False, cases=(weak,))[0]
        update = bench.bench_update(reference=False)
        bar.update(1)

        def measure(n: int) -> dict[str, Any]:
            bar.set_description(f"capacity: {n} people")
            summary = run_load(
                n,
                answers=args.capacity_answers,
                think=args.capacity_think,
                queries=args.queries,
                cache_dir=args.cache_dir,
                serve_args=("--no-prerender",) if args.no_prerender else (),
            )
            bar.update(1)
            return summary

        def report(summary: dict[str, Any]) -> None:
            ok = summary["next_p95_s"] is not None and summary["next_p95_s"] <= args.capacity_target
            lost = summary["lost"] + summary["duplicated"] + summary["unexpected"]
            bar.write(
                f"  {summary['sessions']:>4} people: next question p50 {summary['next_p50_s']} s,"
                f" p95 {summary['next_p95_s']} s, {summary['answers_per_second']} answers/s, "
                f"{lost} lost or duplicated, load {summary['load_before']} -> "
                f"{summary['load_after']}  {'within' if ok and not lost else 'over'} the target",
                file=sys.stderr,
            )

        good, bad, tried = sweep(
            measure,
            args.capacity_start,
            target=args.capacity_target,
            max_runs=args.capacity_runs,
            on_run=report,
        )
    finally:
        bar.close()
    bound = f"{bad} did not" if bad is not None else "more were not tried"
    print(
        f"This host holds about {good} people at once: the next question within "
        f"{args.capacity_target:g} s for 95 % of answers, nothing lost ({bound}; "
        f"{len(tried)} runs)."
    )
    print(
        f"Host speed: query selection by weak information gain over 100,000 candidates "
        f"{selection['seconds'] * 1000:.0f} ms, a belief update "
        f"{update['seconds'] * 1000:.0f} ms (`dempref bench`), load average "
        f"{selection['load']:.1f} when measured."
    )
    return 0
