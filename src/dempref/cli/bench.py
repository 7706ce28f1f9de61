"""``dempref bench``: time the core engine against plain NumPy references."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from dempref.cli._common import check_output_file, progress, write_json
from dempref.ranges import ranged

NAME = "bench"
HELP = "time query selection and belief updates against naive references"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--queries",
        type=ranged("bench_queries"),
        default=None,
        metavar="N",
        help="candidate queries for the selection benchmark (default 500,000; 100,000 "
        "with --reward gp)",
    )
    parser.add_argument(
        "--reward",
        choices=BENCHES,  # a registered reward without a naive reference is refused here
        default="linear",
        help="linear (default): w . Phi; gp: a GP reward with 200 random features",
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


def _linear(n_queries: int | None, reference: bool, on_step: Callable) -> list[dict]:
    from dempref.bench import compare as bench

    n = 500_000 if n_queries is None else n_queries
    rows = bench.bench_selection(n, reference=reference, on_step=on_step)
    rows.append(bench.bench_update(reference=reference, on_step=on_step))
    return rows


def _gp(n_queries: int | None, reference: bool, on_step: Callable) -> list[dict]:
    from dempref.bench.gp import bench_gp

    n = 100_000 if n_queries is None else n_queries
    return bench_gp(n, reference=reference, on_step=on_step)


def _linear_steps() -> int:
    from dempref.bench import compare as bench

    return len(bench.SELECTION_CASES) + 1


BENCHES: dict[str, tuple[Callable[[], int], Callable[..., list[dict[str, Any]]]]] = {
    "linear": (_linear_steps, _linear),
    "gp": (lambda: 2, _gp),
}
"""The reward models that have naive references to be timed against: their number of
steps and their benchmark. A reward model registered without one is refused by name."""


def run(args: argparse.Namespace) -> int:
    from dempref.bench import compare as bench

    reference = not args.no_reference
    check_output_file("--json", args.json)
    count_steps, benchmark = BENCHES[args.reward]
    steps = count_steps() + int(args.memory)
    bar = progress(steps, "dempref bench", unit="step")
    started = [False]

    def on_step(operation: str) -> None:
        if started[0]:
            bar.update(1)
        started[0] = True
        bar.set_description(f"dempref bench: {operation}")

    try:
        rows = benchmark(args.queries, reference, on_step)
        if args.memory:
            on_step("peak memory")
            load = bench.load_average()
            rows.append(
                {
                    "operation": "peak memory, selection over 5,000,000 candidates",
                    **bench.peak_memory(),
                    "load": load,
                }
            )
        bar.update(1)
    finally:
        bar.close()
    print(format_table(rows))
    if args.json:
        write_json(args.json, rows)
    return 0


HEADER = (
    "operation",
    "dempref",
    "NumPy path",
    "naive",
    "NumPy/dempref",
    "naive/dempref",
    "same query",
    "load",
)


def format_table(rows: list[dict]) -> str:
    """The figures as a Markdown table, one row per operation."""
    lines = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    for row in rows:
        lines.append("| " + " | ".join(_cells(row)) + " |")
    return "\n".join(lines)


def _cells(row: dict) -> list[str]:
    load = f"{row['load']:.1f}" if "load" in row else ""
    if "peak_mib" in row:
        since = " during the selection" if row.get("peak_reset") else ""
        memory = (
            f"{row['peak_mib']:.0f} MiB peak RSS{since} ({row['before_mib']:.0f} before the "
            "selection, "
            f"of which queries {row['queries_mib']:.0f}, file-backed library pages "
            f"{row['libraries_file_mib']:.0f})"
        )
        return [row["operation"], memory, "", "", "", "", "", load]
    numpy_path = f"{row['numpy_seconds'] * 1000:.0f} ms" if "numpy_seconds" in row else "(same)"
    if row["operation"].startswith("belief"):
        numpy_path = ""
    operation = row["operation"]
    if "n_queries" in row:
        operation += f", {row['n_queries']:,} queries"
    cells = [operation, f"{row['seconds'] * 1000:.1f} ms", numpy_path]
    cells.append(f"{row['reference_seconds']:.2f} s" if "reference_seconds" in row else "")
    cells.append(f"{row['numpy_speedup']:.1f}x" if "numpy_speedup" in row else "")
    cells.append(f"{row['speedup']:.1f}x" if "speedup" in row else "")
    same = row.get("same_choice")
    cells.append("" if same is None else ("yes" if same else "DIFFERENT"))
    cells.append(load)
    return cells
