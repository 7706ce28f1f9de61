"""The table of ranges with the flags that take each (``docs/reliability.md``):
read from the parsers, so it lives with the command line."""

from __future__ import annotations

from dempref.ranges import RANGES


def flags_by_range() -> dict[str, list[str]]:
    """The flags of every subcommand that take each range (``"simulate --beta"``)."""
    import argparse as _argparse

    from dempref.cli import build_parser

    found: dict[str, list[str]] = {name: [] for name in RANGES}
    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, _argparse._SubParsersAction))
    for command, sub in sorted(commands.choices.items()):
        for action in sub._actions:
            name = getattr(action.type, "range_name", None)
            if name is not None and action.help != _argparse.SUPPRESS:  # not a former flag
                found[name].append(f"{command} {action.option_strings[0]}")
    return found


def ranges_table() -> str:
    """:data:`RANGES` as a Markdown table with the flags that take each (the one in
    ``docs/reliability.md``, kept equal by a test)."""
    flags = flags_by_range()
    lines = ["| range | accepts | what | flags |", "|---|---|---|---|"]
    for name, entry in RANGES.items():
        taken = ", ".join(f"`{flag}`" for flag in flags[name])
        lines.append(f"| `{name}` | {entry.describe()} | {entry.what} | {taken} |")
    return "\n".join(lines)
