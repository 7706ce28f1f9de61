"""The paper's claims against our results: one table from the experiments' summaries.

Every experiment folder written by :func:`dempref.experiments.runner.run_experiment`
holds a ``summary.json`` with its verdicts; :func:`claims_table` gathers them, with what
the paper reported beside each, into the ``README.md`` of a results folder
(``dempref results DIR``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from dempref.experiments import EXPERIMENTS

PAPER = {
    "H1": "one demonstration: the 0-demo learner needs 30 (Driver), 35 (Lander), 20 (Fetch) "
    "queries to match it at 10",
    "H2": "3 demos beat 1 on Driver and Lander (Driver early only); they hurt on Fetch",
    "H2'": "3 demos beat none everywhere",
    "H3": "users rated DemPref's robot better at the task (p < 0.05, Wilcoxon)",
    "H4": "users preferred to train with DemPref (p < 0.05); here: test-variant reward",
    "H5": "information gain learns faster than volume removal in every domain",
    "H5/H6": "weak queries learn faster than strict",
    "H6": "information gain gets fewer wrong answers",
    "H8": "demonstrations first are consistently, if slightly, better",
    "H8'": "a demonstration (in either order) beats none",
    "H9": "optimal stopping ends near the best cumulative reward",
    "AE": "using About Equal answers helps",
    "δ": "weak queries help with delta unknown; knowing delta helps",
}
"""What the paper reports for each hypothesis (its figures have no numbers for most)."""


def read_summaries(results_dir: Path) -> list[tuple[str, dict[str, Any]]]:
    """``(folder name, summary)`` of every experiment folder under ``results_dir``."""
    out = []
    for name in EXPERIMENTS:
        path = results_dir / name / "summary.json"
        if path.is_file():
            out.append((name, json.loads(path.read_text())))
    return out


def _ours(record: dict[str, Any]) -> str:
    if record.get("difference") is None:
        return record.get("evidence", "")
    return (
        f"{record['mean_a']:.3f} vs {record['mean_b']:.3f} "
        f"(difference {record['difference']:+.3f} "
        f"[{record['ci_low']:+.3f}, {record['ci_high']:+.3f}], n = {record['n']}, "
        f"Holm p = {record['p_holm']:.2g})"
    )


def claims_table(results_dir: Path) -> str:
    """Markdown: one row per (experiment, claim, domain)."""
    lines = [
        "| experiment | hypothesis | claim | paper | domain | ours | verdict |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, summary in read_summaries(results_dir):
        for record in summary.get("findings", []):
            lines.append(
                f"| [{name}]({name}/report.md) | {record['hypothesis']} | {record['claim']} | "
                f"{PAPER.get(record['hypothesis'], '')} | {record['domain']} | "
                f"{_ours(record)} | **{record['verdict']}** |"
            )
    return "\n".join(lines)


def verdict_counts(results_dir: Path) -> dict[str, int]:
    """How many (claim, domain) verdicts of each kind."""
    counts: dict[str, int] = {}
    for _, summary in read_summaries(results_dir):
        for record in summary.get("findings", []):
            counts[record["verdict"]] = counts.get(record["verdict"], 0) + 1
    return counts
