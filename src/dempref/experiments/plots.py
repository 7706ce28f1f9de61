"""Figures of a sweep, drawn with Matplotlib (Agg) into PNG files."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from dempref.experiments.results import Table, mean_se


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


MAX_COLUMNS = 4
"""Panels per row of a figure; more wrap to further rows."""


def _panels(n: int):
    plt = _pyplot()
    columns = min(n, MAX_COLUMNS)
    rows = -(-n // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.4 * rows), squeeze=False)
    for extra in axes.ravel()[n:]:
        extra.set_visible(False)
    return plt, fig, axes.ravel()[:n]


def _save(fig: Any, legend_axes: Any, title: str, path: Path) -> Path:
    """Legend on ``legend_axes``, the title, then write ``path`` and free the figure."""
    legend_axes.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def is_weak(variant: str) -> bool:
    """The paper draws weak-query variants dashed."""
    return "weak" in variant.lower()


def family(variant: str) -> str:
    """A variant's label without its query type: strict and weak share a colour."""
    words = re.sub(r"\b(strict|weak)\b", " ", variant)
    return re.sub(r"\s+", " ", words).replace(" ,", ",").strip(" ,")


def alignment_figure(
    table: Table,
    path: Path,
    *,
    title: str,
    variants: list[str] | None = None,
    dashed: Callable[[str], bool] = is_weak,
    column: str = "alignment",
    ylabel: str = "alignment m",
    domains: list[str] | None = None,
    reference: dict[str, tuple[Any, Any]] | None = None,
) -> Path:
    """Mean ± standard error of ``column`` against query number; a panel per domain.

    ``reference`` maps a domain to ``(query numbers, values)`` drawn as black points (the
    authors' saved runs)."""
    from matplotlib import ticker

    variants = variants or table.variants
    domains = domains or table.domains
    plt, fig, axes = _panels(len(domains))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    families = list(dict.fromkeys(family(v) for v in variants))
    for ax, domain in zip(axes, domains, strict=True):
        if reference and domain in reference:
            x, y = reference[domain]
            ax.plot(x, y, "ko", markersize=4, label="authors' runs")
        for variant in variants:
            curves = table.curves(domain, variant, column)
            if not curves.size:
                continue
            mean, se = mean_se(curves)
            x = np.arange(len(mean))
            color = colors[families.index(family(variant)) % len(colors)]
            ax.plot(x, mean, linestyle="--" if dashed(variant) else "-", color=color, label=variant)
            ax.fill_between(x, mean - se, mean + se, color=color, alpha=0.2, linewidth=0)
        ax.set_title(domain)
        ax.set_xlabel("query number")
        ax.xaxis.set_major_locator(ticker.MaxNLocator(integer=True))
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    return _save(fig, axes[0], title, path)


def count_bars(
    table: Table, path: Path, *, title: str, columns: tuple[str, ...] = ("wrong", "about_equal")
) -> Path:
    """Bars of the mean number per run of each counted answer kind, per domain and variant."""
    _, fig, axes = _panels(len(table.domains))
    variants = table.variants
    width = 0.8 / max(1, len(columns))
    for ax, domain in zip(axes, table.domains, strict=True):
        x = np.arange(len(variants))
        for j, column in enumerate(columns):
            totals = [
                np.nansum(table.curves(domain, v, column)[:, 1:], axis=1).mean()
                if table.curves(domain, v, column).size
                else 0.0
                for v in variants
            ]
            bars = ax.bar(x + j * width, totals, width, label=column.replace("_", " "))
            ax.bar_label(bars, fmt="%.1f", fontsize=7)
        ax.set_xticks(
            x + width * (len(columns) - 1) / 2, variants, rotation=30, ha="right", fontsize=8
        )
        ax.set_title(domain)
        ax.set_ylabel("answers per run")
    return _save(fig, axes[0], title, path)


def ratio_figure(table: Table, path: Path, *, title: str, column: str = "wrong") -> Path:
    """The fraction of runs whose answer at each query index was ``column`` (e.g. wrong)."""
    return alignment_figure(
        table, path, title=title, column=column, ylabel=f"{column.replace('_', ' ')} ratio"
    )


def stopping_figure(
    curves: dict[str, dict[str, np.ndarray]],
    stops: dict[str, np.ndarray],
    path: Path,
    *,
    title: str,
) -> Path:
    """Cumulative active-learning reward per query (mean over runs) with the mean stopping
    query marked, and a histogram of the stopping query, per domain."""
    plt = _pyplot()
    from matplotlib import ticker

    domains = list(curves)
    fig, axes = plt.subplots(2, len(domains), figsize=(4.2 * len(domains), 6), squeeze=False)
    for k, domain in enumerate(domains):
        ax = axes[0, k]
        for variant, values in curves[domain].items():
            mean, se = mean_se(values)
            x = np.arange(1, len(mean) + 1)
            ax.plot(x, mean, label=variant)
            ax.fill_between(x, mean - se, mean + se, alpha=0.2, linewidth=0)
        stop = stops[domain]
        if len(stop):
            ax.axvline(float(np.mean(stop)), color="k", linestyle=":", label="mean stop")
        ax.set_title(domain)
        ax.set_xlabel("query number")
        ax.xaxis.set_major_locator(ticker.MaxNLocator(integer=True))
        ax.set_ylabel("cumulative IG - cost")
        ax.grid(alpha=0.3)
        hist = axes[1, k]
        if len(stop):
            hist.hist(stop, bins=np.arange(0.5, max(stop.max(), 1) + 1.5), color="tab:gray")
        hist.set_xlabel("stopping query")
        hist.set_ylabel("runs")
        for axis in (hist.xaxis, hist.yaxis):  # query numbers and counts of runs
            axis.set_major_locator(ticker.MaxNLocator(integer=True))
    return _save(fig, axes[0, 0], title, path)
