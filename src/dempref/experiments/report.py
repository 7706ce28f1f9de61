"""The outputs of a sweep: results.csv, summary.json, figures and report.md."""

from __future__ import annotations

import json
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from dempref.experiments.plots import alignment_figure
from dempref.experiments.results import Finding, Table, mean_se
from dempref.experiments.spec import Settings

REPORT_QUERIES = (0, 5, 10, 15, 20, 25, 30, 40)


def alignment_table(table: Table, queries: tuple[int, ...] = REPORT_QUERIES) -> str:
    """Markdown table of mean ± s.e. alignment at chosen query numbers."""
    length = max(
        (table.curves(d, v).shape[1] for d in table.domains for v in table.variants), default=0
    )
    shown = [q for q in queries if q < length] or [0]
    if length and length - 1 not in shown:
        shown.append(length - 1)
    lines = [
        "| domain | variant | " + " | ".join(f"q{q}" for q in shown) + " |",
        "|---|---|" + "---|" * len(shown),
    ]
    for domain in table.domains:
        for variant in table.variants:
            curves = table.curves(domain, variant)
            if not curves.size:
                continue
            mean, se = mean_se(curves)
            cells = [f"{mean[q]:.3f} ± {se[q]:.3f}" if q < len(mean) else "" for q in shown]
            lines.append(f"| {domain} | {variant} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def findings_table(findings: list[Finding]) -> str:
    """Markdown table of the hypotheses and whether the data support them."""
    lines = ["| hypothesis | claim | supported | evidence |", "|---|---|---|---|"]
    for f in findings:
        lines.append(
            f"| {f.hypothesis} | {f.claim} | {'yes' if f.supported else 'no'} | {f.statistic} |"
        )
    return "\n".join(lines)


def write_outputs(
    module: ModuleType, rows: list[dict[str, Any]], settings: Settings, out: Path
) -> dict[str, Path]:
    """Write every output of an experiment and return their paths by name."""
    table = Table(rows)
    paths = {"results": table.write_csv(out / "results.csv")}
    summary = {
        "experiment": module.NAME,
        "settings": settings.describe(),
        "alignment": table.summary(),
    }
    paths["summary"] = out / "summary.json"
    paths["summary"].write_text(json.dumps(summary, indent=1, default=_json_default))
    figures = (
        module.figures(table, out)
        if hasattr(module, "figures")
        else [alignment_figure(table, out / f"{module.NAME}-alignment.png", title=module.TITLE)]
    )
    findings = module.findings(table) if hasattr(module, "findings") else []
    extra = module.tables(table) if hasattr(module, "tables") else ""
    lines = [
        f"# {module.TITLE}",
        "",
        f"Experiment `{module.NAME}` of dempref. Settings:",
        "",
        "```json",
        json.dumps(
            settings.describe() | {"queries": settings.queries or module.DEFAULT_QUERIES},
            indent=1,
            default=_json_default,
        ),
        "```",
        "",
        "## Figures",
        "",
        *[f"![{p.stem}]({p.name})" for p in figures],
        "",
        "## Mean alignment (± standard error over runs)",
        "",
        alignment_table(table),
        "",
    ]
    if extra:
        lines += [extra, ""]
    if findings:
        lines += ["## Hypotheses", "", findings_table(findings), ""]
    paths["report"] = out / "report.md"
    paths["report"].write_text("\n".join(lines))
    for figure in figures:
        paths[figure.stem] = figure
    return paths


def _json_default(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    raise TypeError(f"not JSON serializable: {type(value).__name__}")
