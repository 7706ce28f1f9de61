"""The ``dempref`` command.

Each subcommand is one module of this package exposing ``NAME`` (the
subcommand), ``HELP`` (one line), ``add_arguments(parser)`` and
``run(args) -> int``; a new module is a new subcommand. Errors a user can
cause (:class:`~dempref.errors.DemprefError`) end the command with a one-line
message and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence

from dempref.cli._common import OneLineParser
from dempref.errors import DemprefError


def _commands() -> list:
    modules = []
    for info in pkgutil.iter_modules(__path__):
        if not info.name.startswith("_"):
            modules.append(importlib.import_module(f"{__name__}.{info.name}"))
    return sorted(modules, key=lambda m: m.NAME)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = OneLineParser(
        prog="dempref",
        description="Learn a reward from demonstrations and easy preference questions (DemPref).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in _commands():
        command = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(command)
        command.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dempref`` console script."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, or a bad argument already reported in one line
        return int(exc.code or 0)
    try:
        return int(args._run(args) or 0)
    except DemprefError as exc:
        print(f"dempref {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"dempref {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
