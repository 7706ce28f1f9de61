"""The outputs of a sweep: results.csv, summary.json, figures and report.md."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from dempref.experiments.plots import alignment_figure
from dempref.experiments.results import Finding, Table, mean_se
from dempref.experiments.spec import Settings
from dempref.rewards import reward_class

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
            if not np.isfinite(curves).any():  # none, or a reward without weights to align
                continue
            mean, se = mean_se(curves)
            cells = [f"{mean[q]:.3f} ± {se[q]:.3f}" if q < len(mean) else "" for q in shown]
            lines.append(f"| {domain} | {variant} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def findings_table(findings: list[Finding]) -> str:
    """Markdown table of the hypotheses, one verdict per (hypothesis, domain)."""
    lines = [
        "| hypothesis | claim | domain | verdict | evidence |",
        "|---|---|---|---|---|",
    ]
    for f in findings:
        lines.append(
            f"| {f.hypothesis} | {f.claim} | {f.domain} | **{f.verdict}** | {f.statistic} |"
        )
    return "\n".join(lines)


VERDICT_RULE = (
    "A verdict is *supported* when a one-sided paired t-test over runs (the same simulated "
    "users under both variants) gives p < 0.05 after Holm correction across the "
    "hypothesis's domains, *contradicted* when the opposite direction is significant in the "
    "same way, and otherwise *not significant* (the mean favours the claim) or *opposite, "
    "not significant*. The Wilcoxon signed-rank p and the 95 % interval of the mean "
    "difference are given beside it."
)


def finding_record(finding: Finding) -> dict[str, Any]:
    """A finding as JSON-ready data (for ``summary.json``)."""
    record: dict[str, Any] = {
        "hypothesis": finding.hypothesis,
        "claim": finding.claim,
        "domain": finding.domain,
        "verdict": finding.verdict,
        "p_holm": _finite(finding.p_holm),
        "p_holm_opposite": _finite(finding.p_holm_opposite),
        "p_shown": finding.p_shown[0],
        "p_value": _finite(finding.p_shown[1]),
        "evidence": finding.statistic,
    }
    if finding.comparison is not None:
        record |= {
            k: _finite(v) if isinstance(v, float) else v
            for k, v in asdict(finding.comparison).items()
        }
    return record


def _finite(value: float) -> float | None:
    return float(value) if value is not None and np.isfinite(value) else None


def write_outputs(
    module: ModuleType, rows: list[dict[str, Any]], settings: Settings, out: Path
) -> dict[str, Path]:
    """Write every output of an experiment and return their paths by name."""
    table = Table(rows)
    paths = {"results": table.write_csv(out / "results.csv")}
    findings = module.findings(table) if hasattr(module, "findings") else []
    summary = {
        "experiment": module.NAME,
        "title": module.TITLE,
        "protocol": settings.protocol,
        "settings": settings.describe(),
        "findings": [finding_record(f) for f in findings],
        "alignment": table.summary(),
    }
    if hasattr(module, "summary_extra"):
        summary |= module.summary_extra(table)
    paths["summary"] = out / "summary.json"
    paths["summary"].write_text(json.dumps(summary, indent=1, default=_json_default))
    figures = (
        module.figures(table, out)
        if hasattr(module, "figures")
        else [alignment_figure(table, out / f"{module.NAME}-alignment.png", title=module.TITLE)]
    )
    extra = module.tables(table) if hasattr(module, "tables") else ""
    protocol = []
    if settings.protocol is not None:
        from dempref.experiments.protocols import protocol_of

        protocol = [protocol_of(module, settings.protocol).markdown(), ""]
    lines = [
        f"# {module.TITLE}" + (f": the `{settings.protocol}` protocol" if protocol else ""),
        "",
        *protocol,
        f"Experiment `{module.NAME}` of dempref. Settings:",
        "",
        *(
            [
                f"Every learner's reward is `{settings.reward}` (a Gaussian process); its "
                "alignment is that of each belief sample's least-squares linear fit.",
                "",
            ]
            if not reward_class(settings.reward).linear_in_features
            else []
        ),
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
        lines += ["## Hypotheses", "", VERDICT_RULE, "", findings_table(findings), ""]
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
