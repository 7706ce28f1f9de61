"""What a learned reward says about each feature, in terms a person can read.

For a reward that is not linear in the features (a GP reward), a weight per
feature does not exist. The result page shows instead, per feature, the
partial dependence of the learned reward on it (:mod:`dempref.rewards.gp.partial_dependence`:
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

In words, with a domain's :class:`~dempref.domains.base.FeatureWords`: the shape
says which way is good in the feature's own phrases ("better when it keeps closer to
the lane centre") and an optimum in the domain's units ("best when the distance from
a lane centre is about 0.3 lane widths", or by its rank among the robot's random
tries); the effect says how much it matters as the choice it decides: if two
trajectories differed only in this feature, across its typical values, the learned
reward would pick the better one with probability ``sigmoid(β · effect)`` (the
strict choice model of the person's rationality ``β``), "about 8 times in 10".

A linear reward reads the same way (:func:`weights_in_words`): each weight's sign in
the feature's phrases, its effect the weight times the feature's typical range. How
sure the robot is overall (:func:`agreement`) is the share of pairs of its
trajectories on which the estimate chooses as a reward drawn from the belief would:
what it expects of its choices if what the person wants is among what it still
thinks possible.

Pure functions of the belief's rewards (``features -> (M, N)``, e.g.
:meth:`dempref.learner.Learner.reward_samples`) and a set of trajectories; no I/O.
The app's result page and ``dempref learn`` print them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from dempref.domains.base import Domain, FeatureWords
from dempref.rewards.gp.partial_dependence import (
    PartialDependence,
    RewardSamples,
    partial_dependence,
)
from dempref.util.seeding import RngLike, as_generator

GRID_SIZE = 25
"""Points of each feature's grid."""

INTERIOR = 0.2
"""An optimum counts as inside the range when both ends are lower (or higher) by at
least this fraction of the effect."""

SURE = 2 / 3
"""A shape is stated plainly when at least this fraction of the samples agree with it."""

SMALL = 0.05
"""An effect below this fraction of the largest effect counts as "little effect"."""

TYPICAL_RANGE = (0.02, 0.98)
"""A feature's typical values: these quantiles over the trajectories."""

MATTERS = ((0.9, "a lot"), (0.75, "clearly"), (0.6, "somewhat"), (0.0, "little"))
"""How much a feature matters, by the share of choices it decides (the first level met)."""

SURENESS = ((0.95, "very sure"), (0.85, "fairly sure"), (0.7, "somewhat sure"), (0.0, "unsure"))
"""How sure the robot is, by its expected share of choices made as the person would."""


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
    rewards: RewardSamples,
    trajectories: np.ndarray,
    names: Sequence[str],
    *,
    words: Sequence[FeatureWords] | None = None,
    beta: float = 1.0,
) -> list[dict[str, Any]]:
    """Per feature: its partial dependence (grid, mean, 5-95 % band), effect with its
    interval, shape with its place, certainty, and words; in the features' order.

    Args:
        rewards: features ``(N, d)`` -> rewards ``(M, N)`` under each belief sample.
        trajectories: ``(N, d)`` the set the grids and the other features come from.
        names: the ``d`` features' names.
        words: how each feature reads (default: generic words of its name).
        beta: the person's rationality in the choice model, for "how much it matters".

    Returns:
        per feature a dict with ``feature``, ``label``, ``grid``, ``mean``, ``lower``,
        ``upper``, ``effect``, ``effect_interval``, ``shape``, ``optimum``,
        ``certainty``, ``phrase`` (words, optimum in the domain's units), ``reading``
        (``{"quantity", "unit", "grid"}``: the grid as the quantity, or None),
        ``matters`` and ``matters_interval`` (shares of choices decided) and
        ``matters_text``.
    """
    words = list(words) if words is not None else [Domain.feature_words(n) for n in names]
    trajectories = np.asarray(trajectories, dtype=np.float64)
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
        interval = np.quantile(per_sample, [0.05, 0.95])
        matters = choice_share(beta * effects[i])
        reading = words[i].reading
        out.append(
            {
                "feature": name,
                "label": words[i].label,
                "grid": grid.tolist(),
                "mean": dep.mean.tolist(),
                "lower": dep.lower.tolist(),
                "upper": dep.upper.tolist(),
                "effect": effects[i],
                "effect_interval": interval.tolist(),
                "shape": "flat" if little else kind,
                "optimum": None if little else where,
                "certainty": certainty,
                "phrase": phrase(
                    words[i],
                    "flat" if little else kind,
                    where,
                    certainty,
                    rank=None if where is None else _rank(trajectories[:, i], where),
                ),
                "reading": None
                if reading is None
                else {
                    "quantity": reading.quantity,
                    "unit": reading.unit,
                    "grid": np.asarray(reading.of(grid), dtype=np.float64).tolist(),
                },
                "matters": matters,
                "matters_interval": [choice_share(beta * e) for e in interval],
                "matters_text": matters_text(matters),
            }
        )
    return out


def _rank(values: np.ndarray, value: float) -> float:
    """The share of ``values`` below ``value`` (ties count half)."""
    return float(np.mean(values < value) + 0.5 * np.mean(values == value))


def choice_share(reward_gap: float | np.ndarray) -> Any:
    """The probability that a person of the strict choice model picks the better of two
    trajectories whose rewards (times β) differ by ``reward_gap``: ``sigmoid(gap)``,
    computed without overflow."""
    gap = np.asarray(reward_gap, dtype=np.float64)
    share = np.exp(-np.logaddexp(0.0, -gap))
    return float(share) if share.ndim == 0 else share


def matters_text(share: float) -> str:
    """How much a feature matters, by the share of choices it decides: "clearly: 8 in 10"."""
    level = next(word for threshold, word in MATTERS if share >= threshold)
    return f"{level}: {in_ten(share)}"


def in_ten(share: float) -> str:
    """A share as choices out of ten: "8 in 10", "over 9 in 10" (0.95 and above)."""
    return "over 9 in 10" if share >= 0.95 else f"{round(10 * share)} in 10"


def weights_in_words(
    weights: np.ndarray,
    trajectories: np.ndarray,
    names: Sequence[str],
    *,
    words: Sequence[FeatureWords] | None = None,
    beta: float = 1.0,
) -> list[dict[str, Any]]:
    """A linear reward's belief, feature by feature, in words.

    For feature ``i`` with weight samples ``w_i`` and typical range ``r_i`` (the spread
    of its :data:`TYPICAL_RANGE` quantiles over ``trajectories``), the effect of the
    posterior-mean weight is ``mean(w_i) r_i``: the reward between a trajectory at one
    end of the feature's typical values and one at the other, all else equal.

    Args:
        weights: ``(M, d)`` belief samples.
        trajectories: ``(N, d)`` features of the robot's trajectories (the ranges).
        names: the ``d`` features' names.
        words: how each feature reads (default: generic words of its name).
        beta: the person's rationality in the choice model.

    Returns:
        per feature ``feature``, ``label``, ``weight`` (the mean), ``direction`` (+1 when
        more of the feature is better), ``phrase`` (what the person seems to want),
        ``agree`` (the share of samples whose weight has the mean's sign), ``matters``,
        ``matters_interval`` (shares of choices decided, over the samples' 5-95 %) and
        ``matters_text``; in the features' order.
    """
    weights = np.asarray(weights, dtype=np.float64)
    trajectories = np.asarray(trajectories, dtype=np.float64)
    words = list(words) if words is not None else [Domain.feature_words(n) for n in names]
    low, high = np.quantile(trajectories, TYPICAL_RANGE, axis=0)
    spans = high - low
    mean = weights.mean(axis=0)
    out = []
    for i, name in enumerate(names):
        direction = 1 if mean[i] >= 0 else -1
        effects = direction * weights[:, i] * spans[i]  # > 0: the mean's direction
        matters = choice_share(beta * abs(mean[i]) * spans[i])
        out.append(
            {
                "feature": name,
                "label": words[i].label,
                "weight": float(mean[i]),
                "direction": direction,
                "phrase": words[i].larger if direction > 0 else words[i].smaller,
                "larger": words[i].larger,
                "smaller": words[i].smaller,
                "agree": float(np.mean(np.sign(weights[:, i]) == direction)),
                "matters": matters,
                "matters_interval": [
                    choice_share(beta * e) for e in np.quantile(effects, [0.05, 0.95])
                ],
                "matters_text": matters_text(matters),
            }
        )
    return out


def agreement(
    rewards: np.ndarray,
    estimate: np.ndarray,
    *,
    max_pairs: int = 20_000,
    rng: RngLike = 0,
) -> float:
    r"""How often the estimate chooses as the belief's rewards do, over pairs of trajectories.

    .. math:: a = \frac{1}{M |P|} \sum_m \sum_{(i,j) \in P}
        [\operatorname{sign}(r_{mi} - r_{mj}) = \operatorname{sign}(\hat r_i - \hat r_j)]

    over the pairs ``P`` of distinct trajectories whose estimated rewards differ (all of
    them when there are at most ``max_pairs``, else ``max_pairs`` drawn with ``rng``).
    If what the person wants is distributed as the belief, ``a`` is the expected share
    of the robot's choices between two of its trajectories that the person would make
    too: 1 when every sample ranks the trajectories as the estimate does.

    Args:
        rewards: ``(M, N)`` rewards of ``N`` trajectories under each of ``M`` samples.
        estimate: ``(N,)`` the estimate's rewards (e.g. the posterior mean's).
        max_pairs: pairs compared at most.
        rng: draws the pairs when there are more.
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    estimate = np.asarray(estimate, dtype=np.float64)
    n = estimate.shape[0]
    if n < 2:
        return 1.0
    if n * (n - 1) // 2 <= max_pairs:
        first, second = np.triu_indices(n, k=1)
    else:
        generator = as_generator(rng)
        first = generator.integers(0, n, size=max_pairs)
        second = (first + generator.integers(1, n, size=max_pairs)) % n  # never the same
    estimated = np.sign(estimate[first] - estimate[second])
    kept = estimated != 0
    if not kept.any():
        return 1.0
    believed = np.sign(rewards[:, first[kept]] - rewards[:, second[kept]])
    return float(np.mean(believed == estimated[kept]))


def sureness(share: float) -> dict[str, Any]:
    """How sure the robot is, in words, from its :func:`agreement` ``share``."""
    level = next(word for threshold, word in SURENESS if share >= threshold)
    return {
        "agreement": share,
        "level": level,
        "text": f"The robot is {level} of what you want: by its own reckoning, it would "
        f"choose as you do in {in_ten(share).replace(' in ', ' of ')} pairs of its "
        "trajectories.",
    }


def phrase(
    words: FeatureWords | str,
    kind: str,
    where: float | None,
    certainty: float = 1.0,
    *,
    rank: float | None = None,
) -> str:
    """A shape in words: "better when it keeps closer to the lane centre", "best when the
    tilt is about 12°", ...; prefixed by "perhaps" when fewer than :data:`SURE` of the
    samples agree.

    Args:
        words: the feature's words, or its name (generic words).
        kind: ``"increasing"``, ``"decreasing"``, ``"peak"``, ``"dip"`` or ``"flat"``.
        where: the feature's value at an interior optimum.
        certainty: the share of samples that agree.
        rank: the share of the robot's trajectories below ``where``, for a feature
            without a :class:`~dempref.domains.base.Reading`.
    """
    if isinstance(words, str):
        words = Domain.feature_words(words)
    if kind == "flat":
        return f"{words.label} matters little"
    if kind == "increasing":
        said = f"better when it {words.larger}"
    elif kind == "decreasing":
        said = f"better when it {words.smaller}"
    else:
        best = "best" if kind == "peak" else "worst"
        if words.reading is not None:
            said = (
                f"{best} when the {words.reading.quantity} is about {words.reading.format(where)}"
            )
        elif rank is not None:
            said = (
                f"{best} at a {words.label} above {round(100 * rank)} % of the robot's random tries"
            )
        else:
            said = f"{best} near {words.label} = {where:.3g}"
    return said if certainty >= SURE else f"perhaps {said}"


def top_two(summary: Sequence[dict[str, Any]]) -> tuple[int, int] | None:
    """The two features of the largest effects, for a two-feature map (None if d < 2)."""
    if len(summary) < 2:
        return None
    order = np.argsort([-s["effect"] for s in summary], kind="stable")
    return int(order[0]), int(order[1])
