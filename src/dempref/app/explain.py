"""Plain-words explanations of how the options of a query differ, feature by feature.

Each feature of a domain has a phrase for the option with the *larger* value
("keeps closer to the lane centre"). Differences are compared on the scale of
the feature's spread over the query set, so the explanation names the
features that really differ and calls the rest similar. One trajectory (a
demonstration, the robot's choice) is described against the query set's
trajectories the same way: the features where it ranks among the highest or
lowest, with a phrase for each direction. The phrases are the domain's own
(``Domain.phrases``: per feature, what a larger and a smaller value does).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dempref.app.facts import domain_facts

SIMILAR = 0.15
"""Differences below this fraction of a feature's spread count as similar."""

TYPICAL = (0.25, 0.75)
"""A feature ranking between these fractions of the reference set is typical."""


def feature_phrase(domain: str, name: str) -> str:
    """The phrase for the option with the larger value of feature ``name``."""
    found = domain_facts(domain).phrases.get(name)
    return found[0] if found else f"scores higher on {name.replace('_', ' ')}"


def explain(
    domain: str,
    feature_names: Sequence[str],
    features: np.ndarray,
    scale: np.ndarray | None = None,
    *,
    labels: Sequence[str] = ("A", "B"),
    max_items: int = 3,
) -> dict:
    """How two options differ, in plain words.

    Args:
        domain: domain name (for the phrases).
        feature_names: ``d`` names.
        features: ``(2, d)`` features of options A and B.
        scale: ``(d,)`` spread of each feature over the query set (default 1).
        labels: names of the two options.
        max_items: at most this many differences in the sentence.

    Returns:
        ``{"text": sentence, "items": [{"feature", "larger", "phrase", "difference",
        "relative"}, ...]}`` sorted by relative difference, largest first.
    """
    features = np.asarray(features, dtype=np.float64)
    difference = features[0] - features[1]
    spread = np.ones(len(difference)) if scale is None else np.asarray(scale, dtype=np.float64)
    relative = np.abs(difference) / np.where(spread > 0, spread, 1.0)
    items = []
    for i in np.argsort(-relative, kind="stable"):
        larger = labels[0] if difference[i] > 0 else labels[1]
        items.append(
            {
                "feature": feature_names[i],
                "larger": larger if relative[i] >= SIMILAR else None,
                "phrase": feature_phrase(domain, feature_names[i]),
                "difference": float(difference[i]),
                "relative": float(relative[i]),
            }
        )
    clear = [item for item in items if item["larger"] is not None][:max_items]
    if not clear:
        text = f"{labels[0]} and {labels[1]} are very similar in every respect."
    else:
        text = "; ".join(f"{item['larger']} {item['phrase']}" for item in clear) + "."
        similar = [item["feature"] for item in items if item["larger"] is None]
        if similar:
            text += f" They are similar in {', '.join(similar)}."
    return {"text": text, "items": items}


def lower_phrase(domain: str, name: str) -> str:
    """The phrase for a trajectory with a smaller value of feature ``name``."""
    found = domain_facts(domain).phrases.get(name)
    return found[1] if found else f"scores lower on {name.replace('_', ' ')}"


def describe(
    domain: str,
    feature_names: Sequence[str],
    features: np.ndarray,
    reference: np.ndarray | None = None,
    *,
    max_items: int = 3,
) -> str:
    """One trajectory in plain words, compared with the trajectories of ``reference``.

    Args:
        domain: domain name (for the phrases).
        feature_names: ``d`` names.
        features: ``(d,)`` features of the trajectory.
        reference: ``(N, d)`` features of typical trajectories (the query set's);
            without it, the features are listed as numbers.
        max_items: at most this many features named.

    Returns:
        e.g. "Compared with the robot's random tries, it keeps closer to the lane
        centre and keeps further from the other car. Typical in speed and heading."
    """
    features = np.asarray(features, dtype=np.float64)
    if reference is None or len(reference) == 0:
        return ", ".join(f"{n} {v:+.2f}" for n, v in zip(feature_names, features, strict=True))
    reference = np.asarray(reference, dtype=np.float64)
    # Mid-rank of the value among the reference trajectories (ties count half).
    rank = ((reference < features).sum(axis=0) + 0.5 * (reference == features).sum(axis=0)) / len(
        reference
    )
    low, high = TYPICAL
    items = []
    for i in np.argsort(-np.abs(rank - 0.5), kind="stable"):
        if rank[i] >= high:
            items.append(feature_phrase(domain, feature_names[i]))
        elif rank[i] <= low:
            items.append(lower_phrase(domain, feature_names[i]))
    named = items[:max_items]
    typical = [
        n.replace("_", " ") for n, r in zip(feature_names, rank, strict=True) if low < r < high
    ]
    if not named:
        return "A typical try: like most of the robot's random tries in every respect."
    text = "Compared with the robot's random tries, it " + _join(named) + "."
    if typical:
        text += f" Typical in {_join(typical)}."
    return text


def _join(parts: Sequence[str]) -> str:
    return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1]
