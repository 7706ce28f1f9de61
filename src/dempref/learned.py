"""What a learned reward says about each feature, in terms a person can read.

For a reward that is not linear in the features (a GP reward), a weight per
feature does not exist. The result page shows instead, per feature, the
partial dependence of the learned reward on it (:mod:`dempref.gp.partial_dependence`:
the other features at their medians over the query set, each sample's curve
centred) and three readable facts drawn from it:

- the *effect*: how much the posterior-mean reward changes across the feature's
  typical values (its 2nd to 98th percentile): the rise from the mean curve's lowest
  point to its highest, with the 90 % interval over the belief samples of that same
  rise (below zero: some samples have it the other way round);
- the *shape*: "higher is better", "lower is better", "best near x" or
  "worst near x" (an optimum inside the range that both ends fall away from by
  at least :data:`INTERIOR` of the effect), or "little effect";
- the *certainty*: the fraction of samples whose own curve has that shape's
  direction (for a monotone shape) or whose optimum lies in the same
  third of the range (for an interior one).

Pure functions of the belief's rewards (``features -> (M, N)``, e.g.
:meth:`dempref.learner.Learner.reward_samples`) and a set of trajectories; no I/O.
The app's result page and ``dempref learn`` print them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from dempref.gp.partial_dependence import PartialDependence, RewardSamples, partial_dependence

GRID_SIZE = 25
"""Points of each feature's grid."""

INTERIOR = 0.2
"""An optimum counts as inside the range when both ends are lower (or higher) by at
least this fraction of the effect."""

SURE = 2 / 3
"""A shape is stated plainly when at least this fraction of the samples agree with it."""

SMALL = 0.05
"""An effect below this fraction of the largest effect counts as "little effect"."""


def dependence(
    rewards: RewardSamples, trajectories: np.ndarray, features: int | tuple[int, int]
) -> PartialDependence:
    """The learned reward along one feature (or two) over ``trajectories`` ``(N, d)``,
    with its band over samples."""
    return partial_dependence(rewards, trajectories, features, grid_size=GRID_SIZE)


def shape(grid: np.ndarray, curve: np.ndarray, effect: float) -> tuple[str, float | None]:
    """The shape of one curve: ``("increasing" | "decreasing" | "peak" | "dip", where)``,
    ``where`` the grid value of an interior optimum (None for a monotone shape)."""
    top, bottom = int(np.argmax(curve)), int(np.argmin(curve))
    ends = curve[[0, -1]]
    if effect > 0 and np.all(curve[top] - ends >= INTERIOR * effect):
        return "peak", float(grid[top])
    if effect > 0 and np.all(ends - curve[bottom] >= INTERIOR * effect):
        return "dip", float(grid[bottom])
    return ("increasing" if curve[-1] >= curve[0] else "decreasing"), None


def _third(grid: np.ndarray, where: np.ndarray) -> np.ndarray:
    return np.clip(((where - grid[0]) / (grid[-1] - grid[0] + 1e-300) * 3).astype(int), 0, 2)


def summarize(
    rewards: RewardSamples, trajectories: np.ndarray, names: Sequence[str]
) -> list[dict[str, Any]]:
    """Per feature: its partial dependence (grid, mean, 5-95 % band), effect with its
    interval, shape with its place, certainty, and a phrase; in the features' order.

    Args:
        rewards: features ``(N, d)`` -> rewards ``(M, N)`` under each belief sample.
        trajectories: ``(N, d)`` the set the grids and the other features come from.
        names: the ``d`` features' names.
    """
    curves = [dependence(rewards, trajectories, i) for i in range(len(names))]
    effects = [float(np.ptp(c.mean)) for c in curves]
    largest = max(effects) if effects else 0.0
    out = []
    for i, (name, dep) in enumerate(zip(names, curves, strict=True)):
        grid = dep.grid[0]
        # Each sample's change between the mean curve's lowest and highest points: its
        # mean is the mean curve's range, and its spread says how sure that change is.
        low, high = int(np.argmin(dep.mean)), int(np.argmax(dep.mean))
        per_sample = dep.samples[:, high] - dep.samples[:, low]
        kind, where = shape(grid, dep.mean, effects[i])
        if kind in ("increasing", "decreasing"):
            sign = np.sign(dep.samples[:, -1] - dep.samples[:, 0])
            certainty = float(np.mean(sign == (1 if kind == "increasing" else -1)))
        else:
            optimum = dep.samples.argmax(axis=1) if kind == "peak" else dep.samples.argmin(axis=1)
            certainty = float(np.mean(_third(grid, grid[optimum]) == _third(grid, where)))
        little = largest <= 0 or effects[i] < SMALL * largest
        out.append(
            {
                "feature": name,
                "grid": grid.tolist(),
                "mean": dep.mean.tolist(),
                "lower": dep.lower.tolist(),
                "upper": dep.upper.tolist(),
                "effect": effects[i],
                "effect_interval": np.quantile(per_sample, [0.05, 0.95]).tolist(),
                "shape": "flat" if little else kind,
                "optimum": None if little else where,
                "certainty": certainty,
                "phrase": phrase(name, "flat" if little else kind, where, certainty),
            }
        )
    return out


def phrase(name: str, kind: str, where: float | None, certainty: float = 1.0) -> str:
    """A shape in words: "higher speed is better", "best near speed = 0.4", ...; prefixed
    by "perhaps" when fewer than :data:`SURE` of the samples agree."""
    words = name.replace("_", " ")
    if kind == "flat":
        return f"{words} matters little"
    if kind == "increasing":
        said = f"higher {words} is better"
    elif kind == "decreasing":
        said = f"lower {words} is better"
    else:
        said = f"{'best' if kind == 'peak' else 'worst'} near {words} = {where:.3g}"
    return said if certainty >= SURE else f"perhaps {said}"


def top_two(summary: Sequence[dict[str, Any]]) -> tuple[int, int] | None:
    """The two features of the largest effects, for a two-feature map (None if d < 2)."""
    if len(summary) < 2:
        return None
    order = np.argsort([-s["effect"] for s in summary], kind="stable")
    return int(order[0]), int(order[1])
