"""Server-side plots (Matplotlib, Agg): the belief over the reward weights."""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np

from dempref.errors import DependencyNotInstalled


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
