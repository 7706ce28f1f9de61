"""Server-side plots (Matplotlib, Agg): the belief over the reward weights, and a
nonlinear reward along its features."""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np

from dempref.errors import DependencyNotInstalled
from dempref.gp.partial_dependence import PartialDependence


def weights_png(weights: np.ndarray, feature_names: Sequence[str]) -> bytes:
    """A violin plot of the belief samples ``(M, d)`` per feature, as PNG bytes.

    The marker is the mean of the samples; the bar spans their 5-95 % interval.
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise DependencyNotInstalled("matplotlib", "app") from None
    weights = np.asarray(weights, dtype=np.float64)
    mean = weights.mean(axis=0)
    d = weights.shape[1]
    figure = Figure(figsize=(1.4 * d + 2.0, 3.9), dpi=100)
    FigureCanvasAgg(figure)
    ax = figure.subplots()
    positions = np.arange(d)
    parts = ax.violinplot(weights, positions=positions, showextrema=False, widths=0.8)
    for body in parts["bodies"]:
        body.set_facecolor("#4c78a8")
        body.set_alpha(0.35)
    low, high = np.quantile(weights, [0.05, 0.95], axis=0)
    ax.vlines(positions, low, high, color="#4c78a8", linewidth=2, label="5-95 % of the belief")
    ax.scatter(positions, mean, color="#e45756", zorder=3, label="mean")
    ax.axhline(0, color="0.6", linewidth=0.8)
    ax.set_xticks(positions, [str(n) for n in feature_names])
    ax.set_ylim(-1.05, 1.05)
    ax.set_ylabel("weight")
    ax.set_title("What the robot learned you want (belief over reward weights)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2, fontsize=8, frameon=False)
    figure.tight_layout()
    out = io.BytesIO()
    figure.savefig(out, format="png")
    return out.getvalue()


def reward_png(
    summary: Sequence[dict], pair: tuple[Sequence[str], PartialDependence] | None
) -> bytes:
    """The learned reward along each feature, and over the two that matter most, as PNG.

    One panel per feature of ``summary`` (:func:`dempref.learned.summarize`): the
    posterior-mean curve with its 5-95 % band over the belief samples, on a shared
    scale so that the panels compare; then, with ``pair`` (the two features' names and
    their :class:`~dempref.gp.partial_dependence.PartialDependence`), a map of the mean
    over both.
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise DependencyNotInstalled("matplotlib", "app") from None
    n_panels = len(summary) + (pair is not None)
    columns = min(n_panels, 3)
    rows = -(-n_panels // columns)
    figure = Figure(figsize=(3.4 * columns, 2.9 * rows + 0.6), dpi=100)
    FigureCanvasAgg(figure)
    axes = np.atleast_1d(figure.subplots(rows, columns, squeeze=False)).ravel()
    low = min(min(s["lower"]) for s in summary)
    high = max(max(s["upper"]) for s in summary)
    margin = 0.05 * (high - low or 1.0)
    for ax, s in zip(axes, summary, strict=False):
        grid = np.asarray(s["grid"])
        ax.fill_between(grid, s["lower"], s["upper"], color="#4c78a8", alpha=0.25, lw=0)
        ax.plot(grid, s["mean"], color="#4c78a8", lw=2)
        ax.axhline(0, color="0.6", lw=0.8)
        ax.set_ylim(low - margin, high + margin)
        ax.set_xlabel(str(s["feature"]))
        ax.set_title(s["phrase"], fontsize=9)
    axes[0].set_ylabel("learned reward (centred)")
    if pair is not None:
        (x_name, y_name), dep = pair
        ax = axes[len(summary)]
        image = ax.pcolormesh(dep.grid[0], dep.grid[1], dep.mean.T, cmap="viridis", shading="auto")
        ax.contour(dep.grid[0], dep.grid[1], dep.mean.T, colors="white", linewidths=0.6)
        ax.set_xlabel(str(x_name))
        ax.set_ylabel(str(y_name))
        ax.set_title("both together (mean)", fontsize=9)
        figure.colorbar(image, ax=ax, fraction=0.046)
    for ax in axes[n_panels:]:
        ax.set_visible(False)
    figure.suptitle(
        "What the robot learned you want: the reward along each feature "
        "(others at their medians; band: 5-95 % of the belief)",
        fontsize=10,
    )
    figure.tight_layout()
    out = io.BytesIO()
    figure.savefig(out, format="png")
    return out.getvalue()
