"""Plain-words explanations of how the options of a query differ, feature by feature.

Each feature of a domain has a phrase for the option with the *larger* value
("keeps closer to the lane centre"). Differences are compared on the scale of
the feature's spread over the query set, so the explanation names the
features that really differ and calls the rest similar.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

PHRASES: dict[str, dict[str, str]] = {
    "driver": {
        "lane": "keeps closer to the lane centre",
        "speed": "drives slower (further from the target speed)",
        "heading": "points more straight along the road",
        "collision": "comes closer to the other car",
    },
    "lds": {
        "speed1": "moves system 1 faster",
        "dist1": "keeps system 1 further from its target",
        "speed2": "moves system 2 faster",
        "dist2": "keeps system 2 further from its target",
        "speed3": "moves system 3 faster",
        "dist3": "keeps system 3 further from its target",
    },
    "lunar_lander": {
        "pad_distance": "stays further from the landing pad on average",
        "angle": "stays more upright",  # 15 exp(-|angle|): larger is more upright
        "velocity": "moves faster",
        "final_distance": "ends further from the landing pad",
    },
    "tosser": {
        "range": "throws the capsule further",
        "altitude": "throws the capsule higher",
        "flips": "flips the capsule more often",
        "basket": "lands the capsule closer to a basket",  # exp(-3 distance)
    },
    "fetch": {
        "goal": "stays further from the goal on average",
        "table": "keeps the gripper higher above the table",
        "obstacle": "keeps further from the box",
    },
}
"""Per domain and feature: what the option with the larger value does."""

SIMILAR = 0.15
"""Differences below this fraction of a feature's spread count as similar."""


def feature_phrase(domain: str, name: str) -> str:
    """The phrase for the option with the larger value of feature ``name``."""
    return PHRASES.get(domain, {}).get(name, f"scores higher on {name.replace('_', ' ')}")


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


def describe(domain: str, feature_names: Sequence[str], features: np.ndarray) -> str:
    """One line listing the features of one trajectory, e.g. for a kept demonstration."""
    return ", ".join(f"{n} {v:+.2f}" for n, v in zip(feature_names, features, strict=True))
