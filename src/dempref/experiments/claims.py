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
from dempref.experiments.spec import PROTOCOLS

PAPER = {
    "H1": "one demonstration: the 0-demo learner needs 30 (Driver), 35 (Lander), 20 (Fetch) "
    "queries to match it at 10",
    "H2": "3 demos beat 1 on Driver and Lander (Driver early only); they hurt on Fetch",
    "H2 (Fetch)": "on Fetch, 3 demonstrations hurt (lower-quality demonstrations)",
    "H2'": "3 demos beat none everywhere",
    "H3": "users rated DemPref's robot better at the task (p < 0.05, Wilcoxon)",
    "H3 (ours: alignment)": "not a claim of the paper: our measure beside H3",
    "H4": "users preferred to train with DemPref (p < 0.05, Wilcoxon)",
    "H5": "information gain learns faster than volume removal in every domain",
    "H5 (figure)": "weak queries lead to a large improvement under volume removal",
    "H5/H6": "weak queries learn faster than strict",
    "H6": "information gain gets fewer wrong answers",
    "H6 (figure)": "information gain gives fewer wrong and About Equal answers, especially early",
    "H6 (text)": "weak queries consistently decrease the number of wrong answers",
    "H8": "demonstrations first are consistently, if slightly, better",
    "H8'": "a demonstration (in either order) beats none",
    "H9": "optimal stopping ends near each user's best cumulative reward",
    "H9 (fixed count)": "not a claim of the paper: the rule against the best fixed count",
    "AE": "using About Equal answers helps",
    "δ": "weak queries help with delta unknown; knowing delta helps",
}
"""What the paper reports for each hypothesis (its figures have no numbers for most)."""


def read_summaries(results_dir: Path) -> list[tuple[str, dict[str, Any]]]:
    """``(folder, summary)`` of every experiment folder under ``results_dir``: a folder per
    experiment, holding either one sweep or one sweep per protocol (``NAME/PROTOCOL``)."""
    out = []
    for name in EXPERIMENTS:
        path = results_dir / name / "summary.json"
        if path.is_file():
            out.append((name, json.loads(path.read_text())))
        for protocol in PROTOCOLS:
            path = results_dir / name / protocol / "summary.json"
            if path.is_file():
                out.append((f"{name}/{protocol}", json.loads(path.read_text())))
    return out


def _ours(record: dict[str, Any]) -> str:
    if record.get("difference") is None:
        return record.get("evidence", "")
    return (
        f"{record['mean_a']:.3f} vs {record['mean_b']:.3f} "
        f"(difference {record['difference']:+.3f} "
        f"[{record['ci_low']:+.3f}, {record['ci_high']:+.3f}], n = {record['n']}, "
        f"{_p_words(record)})"
    )


def _p_words(record: dict[str, Any]) -> str:
    """The p the verdict rests on: the opposite direction's for a contradicted claim."""
    if record.get("verdict") == "contradicted":
        p = record.get("p_holm_opposite")
        if p is None:  # a summary written before the opposite p was recorded
            return "Holm p of the opposite direction not recorded"
        return f"Holm p of the opposite = {p:.2g}"
    return f"Holm p = {record['p_holm']:.2g}"


def claims_table(results_dir: Path) -> str:
    """Markdown: one row per (experiment, protocol, claim, domain)."""
    lines = [
        "| experiment | protocol | hypothesis | claim | paper | domain | ours | verdict |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for folder, summary in read_summaries(results_dir):
        name, _, protocol = folder.partition("/")
        for record in summary.get("findings", []):
            lines.append(
                f"| [{name}]({folder}/report.md) | {protocol or 'custom'} | "
                f"{record['hypothesis']} | {record['claim']} | "
                f"{PAPER.get(record['hypothesis'], '')} | {record['domain']} | "
                f"{_ours(record)} | **{record['verdict']}** |"
            )
    return "\n".join(lines)


def verdict_counts(results_dir: Path) -> dict[str, int]:
    """How many (claim, domain) verdicts of each kind (claims not tested included)."""
    counts: dict[str, int] = {}
    for _, summary in read_summaries(results_dir):
        for record in summary.get("findings", []):
            counts[record["verdict"]] = counts.get(record["verdict"], 0) + 1
    return counts


def protocols_index(results_dir: Path) -> str:
    """Markdown: for each experiment, its protocols, each run or why not."""
    lines = ["| experiment | protocol | what it is | runs |", "|---|---|---|---|"]
    for folder, summary in read_summaries(results_dir):
        name, _, protocol = folder.partition("/")
        if not protocol:
            continue
        settings = summary.get("settings", {})
        if summary.get("unavailable"):
            runs = f"not run: {summary['unavailable']}"
        elif summary.get("same_as"):
            runs = f"the runs of `{summary['same_as']}`"
        else:
            runs = f"{settings.get('runs')} users, {_queries_of(name, protocol, settings)}"
            if settings.get("domains"):
                runs += f"; only {', '.join(settings['domains'])}"
        lines.append(
            f"| [{name}]({folder}/report.md) | {protocol} | {summary.get('title', '')} | {runs} |"
        )
    return "\n".join(lines)


def _queries_of(name: str, protocol: str, settings: dict[str, Any]) -> str:
    """Where a protocol's queries came from: the authors' generation, or sets of a size
    (with the smaller sets of the domains it caps)."""
    from dempref.experiments import get
    from dempref.experiments.protocols import protocols_of

    declared = protocols_of(get(name)).get(protocol)
    if declared is not None and declared.options.get("query_source") == "authors":
        return "the authors' query generation"
    size = settings.get("query_set_size")
    if not size:
        return "queries as the experiment makes them"
    caps = {}
    for domain, cap in settings.get("query_set_caps") or ():
        caps.setdefault(cap, []).append(domain)
    capped = "; ".join(f"{cap:,} for {', '.join(d)}" for cap, d in sorted(caps.items()))
    return f"{size:,}-query sets" + (f" ({capped})" if capped else "")


def like_for_like_table(results_dir: Path, experiment: str = "demos") -> str:
    """Markdown: each protocol's mean alignment at the authors' query counts beside the
    authors' saved runs, with the `authors` protocol's difference and whether it is within
    2 standard errors of ours (the authors' own standard errors are not known)."""
    cells: dict[str, dict[tuple[str, int, int], dict[str, Any]]] = {}
    for protocol in PROTOCOLS:
        path = results_dir / experiment / protocol / "summary.json"
        if path.is_file():
            found = json.loads(path.read_text()).get("like_for_like") or []
            cells[protocol] = {(c["domain"], c["demos"], c["query"]): c for c in found}
    if not cells:
        return ""
    keys = sorted(
        {k for found in cells.values() for k in found},
        key=lambda k: (("driver", "lunar_lander", "fetch").index(k[0]) if k[0] in
                       ("driver", "lunar_lander", "fetch") else 9, k[1], k[2]),
    )  # fmt: skip
    header = ["domain", "demos", "query", "authors' saved runs"]
    for protocol in PROTOCOLS:
        if protocol in cells:
            header.append(f"`{protocol}` (mean ± s.e.)")
            if protocol == "authors":
                header += ["difference", "within 2 s.e."]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for key in keys:
        row = [key[0], str(key[1]), str(key[2])]
        theirs = next(found[key]["authors"] for found in cells.values() if key in found)
        row.append(f"{theirs:.3f}")
        for protocol in PROTOCOLS:
            if protocol not in cells:
                continue
            c = cells[protocol].get(key)
            row.append(f"{c['mean']:.3f} ± {c['se']:.3f}" if c else "")
            if protocol == "authors":
                row += (
                    [f"{c['difference']:+.3f}", "yes" if c["within_2se"] else "**no**"]
                    if c
                    else ["", ""]
                )
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)
