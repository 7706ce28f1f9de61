"""``dempref results DIR``: the paper's claims against the experiments in DIR (README.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from dempref.errors import InputError

NAME = "results"
HELP = "gather the verdicts of the experiments in a folder into one table (DIR/README.md)"

INTRO = """# Results: the paper's claims, tested

Each folder holds one experiment as `dempref experiment NAME --out DIR` wrote it, one
subfolder per protocol: `report.md` (the protocol and its sources, settings, figures,
tables, verdicts), `results.csv` (one row per run and query, with `query_index`, the
query's index in its set), `summary.json` (the verdicts and the mean curves) and the
figures. This page gathers every verdict (`dempref results DIR` writes it from the
`summary.json` files).
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", metavar="DIR", help="a folder of experiment folders")
    parser.add_argument(
        "--notes",
        metavar="FILE.md",
        default=None,
        help="Markdown to put after the table (what the numbers mean; kept by hand)",
    )


def run(args: argparse.Namespace) -> int:
    from dempref.experiments.claims import (
        claims_table,
        like_for_like_table,
        protocols_index,
        read_summaries,
        verdict_counts,
    )
    from dempref.experiments.report import VERDICT_RULE

    folder = Path(args.dir)
    if not folder.is_dir():
        raise InputError(f"{folder} is not a folder of experiment results.")
    found = read_summaries(folder)
    if not found:
        raise InputError(
            f"{folder} holds no experiment folder with a summary.json; run "
            "`dempref experiment NAME --out DIR/NAME` first."
        )
    counts = verdict_counts(folder)
    lines = [INTRO]
    index = protocols_index(folder)
    if index.count("\n") > 1:
        lines += [
            "## The protocols",
            "",
            "Each experiment runs under named protocols: `authors` (what the authors' code "
            "did), `paper` (what the paper's text says) and `ours` (our own learners); each "
            "report starts with its protocol's settings and where each comes from.",
            "",
            index,
            "",
        ]
    side = like_for_like_table(folder)
    if side:
        lines += [
            "## Against the authors' saved runs, like for like",
            "",
            "Mean alignment with 0, 1 and 3 demonstrations after 0 / 5 / 10 / 25 queries: the "
            "authors' saved runs (8 each), our run of their protocol, and our `paper` and "
            "`ours` protocols beside them. *Within 2 s.e.*: the difference is at most twice "
            "the standard error of our mean (theirs is not known from their saved means).",
            "",
            side,
            "",
        ]
    lines += [
        "## Every claim",
        "",
        VERDICT_RULE,
        "",
        "Verdicts: " + ", ".join(f"{n} {v}" for v, n in sorted(counts.items())) + ".",
        "",
        claims_table(folder),
        "",
    ]
    if args.notes:
        lines += [Path(args.notes).read_text(), ""]
    out = folder / "README.md"
    out.write_text("\n".join(lines))
    print(f"{out}: {sum(counts.values())} verdicts from {len(found)} experiments")
    return 0
