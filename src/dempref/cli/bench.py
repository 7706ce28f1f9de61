"""``dempref bench``: time the core engine against plain NumPy references."""

from __future__ import annotations

import argparse

from dempref import bench
from dempref.cli._common import check_output_file, write_json

NAME = "bench"
HELP = "time query selection and belief updates against naive references"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--queries",
        type=int,
        default=500_000,
        metavar="N",
        help="candidate queries for the selection benchmark (default 500,000)",
    )
    parser.add_argument(
        "--memory",
        action="store_true",
        help="also measure peak memory of a selection over 5,000,000 candidates",
    )
    parser.add_argument(
        "--no-reference", action="store_true", help="skip the slow naive references"
    )
    parser.add_argument("--json", metavar="OUT.json", help="write the figures as JSON")


def run(args: argparse.Namespace) -> int:
    reference = not args.no_reference
    check_output_file("--json", args.json)
    rows = bench.bench_selection(args.queries, reference=reference)
    rows.append(bench.bench_update(reference=reference))
    if args.memory:
        rows.append(
            {
                "operation": "peak memory, selection over 5,000,000 candidates",
                "peak_mib": bench.peak_memory_mib(),
            }
        )
    for row in rows:
        print(format_row(row))
    if args.json:
        write_json(args.json, rows)
    return 0


def format_row(row: dict) -> str:
    """One line per figure."""
    if "peak_mib" in row:
        return f"{row['operation']}: {row['peak_mib']:.0f} MiB peak RSS"
    text = f"{row['operation']}: {row['seconds'] * 1000:.1f} ms"
    if "reference_seconds" in row:
        text += (
            f"  (naive reference {row['reference_seconds'] * 1000:.0f} ms, "
            f"{row['speedup']:.1f}x faster"
        )
        if "same_choice" in row:
            text += ", same query" if row["same_choice"] else ", DIFFERENT query"
        text += ")"
    return text
