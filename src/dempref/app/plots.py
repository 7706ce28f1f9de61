"""Server-side plots (Matplotlib, Agg): the belief over the reward weights, and a
nonlinear reward along its features, labelled in the domain's words and units."""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np

from dempref.domains.base import Domain, FeatureWords
from dempref.errors import DependencyNotInstalled
from dempref.rewards.gp.partial_dependence import PartialDependence


def _figure(width: float, height: float):  # noqa: ANN202 - a Matplotlib Figure
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise DependencyNotInstalled("matplotlib", "app") from None
    figure = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(figure)
    return figure


def _png(figure) -> bytes:  # noqa: ANN001 - a Matplotlib Figure
    out = io.BytesIO()
    figure.savefig(out, format="png")
    return out.getvalue()


def weights_png(
    weights: np.ndarray,
    feature_names: Sequence[str],
    words: Sequence[FeatureWords] | None = None,
) -> bytes:
    """The belief samples ``(M, d)`` of each feature's weight, one row per feature, as PNG.

    Each row spans weights from -1 to 1 with, at its ends, what a negative and a
    positive weight mean in the feature's own words; the violin is the belief, the
    dot its mean, the bar its 5-95 % interval.
    """
    weights = np.asarray(weights, dtype=np.float64)
    d = weights.shape[1]
    words = list(words) if words is not None else [Domain.feature_words(n) for n in feature_names]
    figure = _figure(7.2, 1.3 * d + 1.4)
    ax = figure.subplots()
    rows = np.arange(d)[::-1]  # the first feature at the top
    parts = ax.violinplot(
        weights, positions=rows, orientation="horizontal", showextrema=False, widths=0.45
    )
    for body in parts["bodies"]:
        body.set_facecolor("#4c78a8")
        body.set_alpha(0.35)
    low, high = np.quantile(weights, [0.05, 0.95], axis=0)
    ax.hlines(rows, low, high, color="#4c78a8", linewidth=2.5, label="90 % of the belief")
    ax.scatter(weights.mean(axis=0), rows, color="#e45756", zorder=3, label="its mean")
    ax.axvline(0, color="0.6", linewidth=0.8)
    for row, word in zip(rows, words, strict=True):
        left, right = _wrap(f"◀ {word.smaller}", 34), _wrap(f"{word.larger} ▶", 34)
        ax.text(-1.02, row + 0.27, left, ha="left", va="bottom", fontsize=8.5, color="0.25")
        ax.text(1.02, row + 0.27, right, ha="right", va="bottom", fontsize=8.5, color="0.25")
    ax.set_yticks(rows, [_wrap(w.label, 18) for w in words], fontsize=10)
    ax.set_ylim(-0.5, d - 0.05)
    ax.set_xlim(-1.05, 1.05)
    ax.set_xlabel("weight: towards the right end, more of what the right says is better")
    ax.set_title("What the robot learned you want (its belief about each feature)", fontsize=11)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.22), ncol=2, fontsize=9, frameon=False)
    figure.tight_layout()
    return _png(figure)


def reward_png(
    summary: Sequence[dict], pair: tuple[Sequence[str], PartialDependence] | None
) -> bytes:
    """The learned reward along each feature, and over the two that matter most, as PNG.

    One panel per feature of ``summary`` (:func:`dempref.learned.summarize`): the
    posterior-mean curve with its 5-95 % band over the belief samples, on a shared
    scale so that the panels compare, along the feature's quantity in the domain's
    units where it has one; then, with ``pair`` (the two features' names and their
    :class:`~dempref.rewards.gp.partial_dependence.PartialDependence`), a map of the mean over
    both.
    """
    n_panels = len(summary) + (pair is not None)
    columns = min(n_panels, 3)
    rows = -(-n_panels // columns)
    figure = _figure(3.6 * columns, 3.1 * rows + 0.7)
    axes = np.atleast_1d(figure.subplots(rows, columns, squeeze=False)).ravel()
    low = min(min(s["lower"]) for s in summary)
    high = max(max(s["upper"]) for s in summary)
    margin = 0.05 * (high - low or 1.0)
    for ax, s in zip(axes, summary, strict=False):
        x, label = _axis(s)
        ax.fill_between(x, s["lower"], s["upper"], color="#4c78a8", alpha=0.25, lw=0)
        ax.plot(x, s["mean"], color="#4c78a8", lw=2)
        ax.axhline(0, color="0.6", lw=0.8)
        ax.set_ylim(low - margin, high + margin)
        ax.set_xlabel(label, fontsize=9)
        ax.set_title(_wrap(s["phrase"], 40), fontsize=9)
    axes[0].set_ylabel("learned reward (0: a typical try)")
    if pair is not None:
        (x_name, y_name), dep = pair
        by_name = {s["feature"]: s for s in summary}
        ax = axes[len(summary)]
        image = ax.pcolormesh(dep.grid[0], dep.grid[1], dep.mean.T, cmap="viridis", shading="auto")
        ax.contour(dep.grid[0], dep.grid[1], dep.mean.T, colors="white", linewidths=0.6)
        ax.set_xlabel(_more(by_name.get(x_name, {"label": x_name})["label"]), fontsize=9)
        ax.set_ylabel(_more(by_name.get(y_name, {"label": y_name})["label"]), fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title("both together: brighter is better", fontsize=9)
        bar = figure.colorbar(image, ax=ax, fraction=0.046)
        bar.set_ticks([])
        bar.set_label("better →", fontsize=9)
    for ax in axes[n_panels:]:
        ax.set_visible(False)
    figure.suptitle(
        "What the robot learned you want, along each feature\n"
        "(the others at typical values; the band holds 90 % of its belief)",
        fontsize=10,
    )
    figure.tight_layout()
    return _png(figure)


def _axis(summary: dict) -> tuple[np.ndarray, str]:
    """A panel's x values and label: the feature's quantity in its unit, or its name."""
    reading = summary.get("reading")
    if reading is None:
        return np.asarray(summary["grid"]), str(summary.get("label", summary["feature"]))
    unit = f" ({reading['unit']})" if reading["unit"] else ""
    return np.asarray(reading["grid"]), f"{reading['quantity']}{unit}"


def _more(label: str) -> str:
    return f"more {label} →"


def _wrap(text: str, width: int) -> str:
    lines, line = [], ""
    for word in text.split():
        if line and len(line) + 1 + len(word) > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}".strip()
    return "\n".join([*lines, line])
