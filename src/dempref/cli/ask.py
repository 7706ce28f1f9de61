"""``dempref ask``: answer preference questions at a terminal.

Each option's animation is written to a GIF file (and opened when a viewer
exists); the person types ``1`` (A), ``2`` (B) or ``0`` (About Equal). The
session lives in the same SQLite store as the web app's, with the same
persistence: resume it with ``--session ID``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

from dempref.cli._common import check_database, check_output_dir, database_errors
from dempref.cli._names import acquisition_choices
from dempref.cli._spec_flags import add_deprecated_alias
from dempref.ranges import ranged

NAME = "ask"
HELP = "answer preference questions at the terminal (animations written to files)"

ANSWERS = {"1": 0, "2": 1, "0": "about_equal"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--domain", default="driver", help="domain (default driver)")
    parser.add_argument("--db", default="dempref.sqlite", metavar="PATH", help="SQLite file")
    parser.add_argument("--session", default=None, metavar="ID", help="resume this session")
    parser.add_argument("--out", default="dempref-media", metavar="DIR", help="animation files")
    choice = parser.add_argument(
        "--choice",
        choices=["weak", "strict"],
        default="weak",
        help="the choice model of the answers: weak (with About Equal, default) or strict",
    )
    add_deprecated_alias(parser, "--query", choice)
    parser.add_argument(
        "--acquisition", choices=acquisition_choices(sort=False), default="information"
    )
    parser.add_argument("--max-queries", type=ranged("max_queries"), default=20, metavar="N")
    parser.add_argument(
        "--cost", type=ranged("cost"), default=0.0, help="query cost epsilon (bits)"
    )
    size = parser.add_argument(
        "--query-set-size",
        type=ranged("app_queries"),
        default=100_000,
        metavar="Q",
        help="queries of the generated set (default 100,000)",
    )
    add_deprecated_alias(parser, "--queries", size)
    parser.add_argument("--cache-dir", default=None, help="cache of generated query sets")
    parser.add_argument("--no-open", action="store_true", help="never open a viewer")
    parser.add_argument(
        "--more",
        type=ranged("max_queries"),
        default=None,
        metavar="N",
        help="with --session of a finished session: ask N more questions",
    )


ENDINGS = {
    "budget": "You answered the most questions this session asks ({n}).",
    "stopping_rule": "The robot stopped asking after {n}: more questions were not worth your time.",
    "user": "You stopped after {n}.",
    "exhausted": "Every candidate question was asked ({n}).",
    "more": "You answered the extra questions you asked for ({n} in all).",
}
"""Why a session ended, in words (``{n}``: its answers)."""


def result_lines(result: dict, session_id: str) -> list[str]:
    """What the robot learned, for the terminal: why the session ended, how sure the robot
    is, and what the person seems to want, feature by feature, in the domain's words."""
    answers = f"{result['n_answers']} answer{'s' if result['n_answers'] != 1 else ''}"
    ending = ENDINGS.get(result["reason"], "The session is finished ({n}).").format(n=answers)
    lines = [ending]
    if result.get("sureness"):
        lines.append(result["sureness"]["text"])
    rows = result.get("weights_in_words") or result.get("features") or []
    if rows:
        lines.append("What you seem to want:")
    for row in rows:
        lines.append(f"  {row['label']}: {row['phrase']} (matters {row['matters_text']})")
    if result["reason"] != "exhausted":
        lines.append(f"To teach it more: dempref ask --session {session_id} --more 5")
    return lines


def _viewer() -> str | None:
    if sys.platform == "darwin":
        return shutil.which("open")
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return shutil.which("xdg-open")
    return None


def run(args: argparse.Namespace) -> int:
    from dempref.app.sessions import AppError, SessionManager
    from dempref.app.store import Store

    check_database("--db", args.db)
    check_output_dir("--out", args.out)
    if args.cache_dir is not None:
        check_output_dir("--cache-dir", args.cache_dir)
    with database_errors("--db", args.db):
        store = Store(args.db)
    manager = SessionManager(
        store, n_queries=args.query_set_size, cache_dir=args.cache_dir, prerender=False
    )
    try:
        if args.session:
            session_id = args.session
            state = manager.state(session_id)
            if args.more and state["done"]:
                manager.more(session_id, args.more)
        else:
            session_id, _ = manager.create(
                {
                    "domain": args.domain,
                    "choice": args.choice,
                    "acquisition": args.acquisition,
                    "max_queries": args.max_queries,
                    "cost": args.cost,
                }
            )
        print(f"session {session_id} (resume with: dempref ask --session {session_id})")
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        viewer = None if args.no_open else _viewer()
        while True:
            query = manager.query(session_id)
            if query["done"]:
                break
            paths = []
            for option in query["options"]:
                data, _ = manager.media(session_id, f"t{option['trajectory']}", "gif")
                path = out / f"{session_id}-q{query['number']}-{option['label']}.gif"
                path.write_bytes(data)
                paths.append(path)
            print(f"\nQuestion {query['number']}: {query['explanation']['text']}")
            for option, path in zip(query["options"], paths, strict=True):
                print(f"  {option['label']}: {path}")
                if viewer:
                    subprocess.Popen([viewer, str(path)], stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL)  # fmt: skip
            choices = "1 = A, 2 = B" + (", 0 = About Equal" if query["answers"][2:] else "")
            while True:
                try:
                    typed = input(f"Which do you prefer? [{choices}, s = stop] ").strip().lower()
                except EOFError:
                    print(f"\nbye; resume with: dempref ask --session {session_id}")
                    return 0
                if typed == "s":
                    manager.stop(session_id)
                    break
                if typed in ANSWERS and ANSWERS[typed] in query["answers"]:
                    manager.answer(session_id, query["query_id"], ANSWERS[typed])
                    break
                print(f"please type {choices} or s")
            if typed == "s":
                continue
        print("\n" + "\n".join(result_lines(manager.result(session_id), session_id)))
        return 0
    except AppError as exc:
        print(f"dempref ask: error: {exc.message}", file=sys.stderr)
        return 2
    finally:
        manager.close()
        manager.store.close()
