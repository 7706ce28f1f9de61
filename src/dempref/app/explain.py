"""Plain-words explanations of how the options of a query differ, and of one trajectory.

What a person notices first comes first: an event one option has and the other
has not (a crash into the other car, leaving the road, a flip, the gripper in the
box: :meth:`Domain.notable <dempref.domains.Domain.notable>`). Then the features,
each with a phrase for the option with the *larger* value ("keeps closer to the
lane centre"). Differences are compared on the scale of the feature's spread over
the query set, so the explanation names the features that really differ and calls
the rest similar, by their names in words ("similar in heading along the road").
One trajectory (a demonstration, the robot's choice) is described against the
query set's trajectories the same way: its events, then the features where it
ranks among the highest or lowest. The words are the domain's own
(:meth:`Domain.feature_words <dempref.domains.Domain.feature_words>`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dempref.app.facts import domain_facts
from dempref.domains.base import FeatureWords, Notable

SIMILAR = 0.15
"""Differences below this fraction of a feature's spread count as similar."""

TYPICAL = (0.25, 0.75)
"""A feature ranking between these fractions of the reference set is typical."""


def feature_words(domain: str, names: Sequence[str]) -> list[FeatureWords]:
    """How each feature of ``names`` reads in domain ``domain``."""
    facts = domain_facts(domain)
    return [facts.feature_words(name) for name in names]


def feature_phrase(domain: str, name: str) -> str:
    """The phrase for the option with the larger value of feature ``name``."""
    return domain_facts(domain).feature_words(name).larger


def lower_phrase(domain: str, name: str) -> str:
    """The phrase for a trajectory with a smaller value of feature ``name``."""
    return domain_facts(domain).feature_words(name).smaller


def events_text(
    notable: Sequence[Sequence[Notable]], labels: Sequence[str] = ("A", "B")
) -> list[str]:
    """The events of two options in words, those only one option has first (in the order
    they happen), then those both have: ``["B crashes into the yellow car", ...]``."""
    kinds = [{event.kind for event in events} for events in notable]
    only, both, seen = [], [], set()
    for label, events, other in zip(labels, notable, reversed(kinds), strict=True):
        for event in events:
            if event.kind not in other:
                only.append((event.time, f"{label} {event.phrase}"))
            elif event.kind not in seen:
                seen.add(event.kind)
                both.append((event.time, f"{labels[0]} {event.phrase}, and so does {labels[1]}"))
    return [text for _, text in sorted(only)] + [text for _, text in sorted(both)]


def _distinct(notable: Sequence[Sequence[Notable]]) -> list[Notable]:
    """The events one option has and the other has not."""
    kinds = [{event.kind for event in events} for events in notable]
    return [
        event
        for events, other in zip(notable, reversed(kinds), strict=True)
        for event in events
        if event.kind not in other
    ]


def explain(
    domain: str,
    feature_names: Sequence[str],
    features: np.ndarray,
    scale: np.ndarray | None = None,
    *,
    labels: Sequence[str] = ("A", "B"),
    max_items: int = 3,
    notable: Sequence[Sequence[Notable]] | None = None,
    weights: np.ndarray | None = None,
) -> dict:
    """How two options differ, in plain words: their events first, then their features.

    With the robot's current estimate (``weights``), each feature's difference is told
    of the option that does better by it ("B stays closer to the goal" rather than "A
    stays further from the goal"): the same fact, but a question that trades one
    feature against another then reads as one (A better here, B better there).

    Args:
        domain: domain name (for the words).
        feature_names: ``d`` names.
        features: ``(2, d)`` features of options A and B.
        scale: ``(d,)`` spread of each feature over the query set (default 1).
        labels: names of the two options.
        max_items: at most this many feature differences in the sentence.
        notable: the events of each option (:meth:`Domain.notable`), if known.
        weights: ``(d,)`` the robot's estimate of the weights, if it has one.

    Returns:
        ``{"text": sentence, "events": [...], "items": [{"feature", "label", "larger",
        "phrase", "option", "said", "difference", "relative"}, ...]}``, items sorted by
        relative difference, largest first; ``said`` is the item's words, of ``option``.
    """
    features = np.asarray(features, dtype=np.float64)
    words = feature_words(domain, feature_names)
    difference = features[0] - features[1]
    spread = np.ones(len(difference)) if scale is None else np.asarray(scale, dtype=np.float64)
    relative = np.abs(difference) / np.where(spread > 0, spread, 1.0)
    items = []
    estimate = None if weights is None else np.asarray(weights, dtype=np.float64)
    for i in np.argsort(-relative, kind="stable"):
        larger, smaller = (labels[0], labels[1]) if difference[i] > 0 else (labels[1], labels[0])
        # The option better by the estimate; without one, the option with more of it.
        told, phrase = larger, words[i].larger
        if estimate is not None and estimate[i] < 0:
            told, phrase = smaller, words[i].smaller
        items.append(
            {
                "feature": feature_names[i],
                "label": words[i].label,
                "larger": larger if relative[i] >= SIMILAR else None,
                "phrase": words[i].larger,
                "option": told,
                "said": f"{told} {phrase}",
                "difference": float(difference[i]),
                "relative": float(relative[i]),
            }
        )
    events = events_text(notable, labels) if notable is not None else []
    # A difference an event of one option already tells is not told again.
    told_by_events = {e.feature for e in _distinct(notable) if e.feature} if notable else set()
    clear = [
        item
        for item in items
        if item["larger"] is not None and item["feature"] not in told_by_events
    ][:max_items]
    parts = events + [item["said"] for item in clear]
    if not parts:
        text = f"{labels[0]} and {labels[1]} are very similar in every respect."
    else:
        text = "; ".join(parts) + "."
        similar = [item["label"] for item in items if item["larger"] is None]
        if similar and clear:
            text += f" They are similar in {_join(similar)}."
        elif similar:
            text += f" Otherwise they are similar in {_join(similar)}."
    return {"text": text, "events": events, "items": items}


def describe(
    domain: str,
    feature_names: Sequence[str],
    features: np.ndarray,
    reference: np.ndarray | None = None,
    *,
    max_items: int = 3,
    notable: Sequence[Notable] | None = None,
) -> str:
    """One trajectory in plain words: its events, then how it compares with the
    trajectories of ``reference``.

    Args:
        domain: domain name (for the words).
        feature_names: ``d`` names.
        features: ``(d,)`` features of the trajectory.
        reference: ``(N, d)`` features of typical trajectories (the query set's);
            without it, each feature is given as its quantity (or its value).
        max_items: at most this many features named.
        notable: the trajectory's events (:meth:`Domain.notable`), if known.

    Returns:
        e.g. "It crashes into the yellow car. Compared with the robot's random tries,
        it keeps closer to the lane centre and drives slower. Typical in heading along
        the road."
    """
    features = np.asarray(features, dtype=np.float64)
    words = feature_words(domain, feature_names)
    lead = f"It {_join([event.phrase for event in notable])}. " if notable else ""
    if reference is None or len(reference) == 0:
        return lead + "; ".join(
            f"{w.label}: {w.reading.format(v) if w.reading else f'{v:+.2f}'}"
            for w, v in zip(words, features, strict=True)
        )
    reference = np.asarray(reference, dtype=np.float64)
    # Mid-rank of the value among the reference trajectories (ties count half).
    rank = ((reference < features).sum(axis=0) + 0.5 * (reference == features).sum(axis=0)) / len(
        reference
    )
    low, high = TYPICAL
    items = []
    for i in np.argsort(-np.abs(rank - 0.5), kind="stable"):
        if rank[i] >= high:
            items.append(words[i].larger)
        elif rank[i] <= low:
            items.append(words[i].smaller)
    named = items[:max_items]
    typical = [w.label for w, r in zip(words, rank, strict=True) if low < r < high]
    if not named:
        return lead + "A typical try: like most of the robot's random tries in every respect."
    text = lead + "Compared with the robot's random tries, it " + _join(named) + "."
    if typical:
        text += f" Typical in {_join(typical)}."
    return text


def _join(parts: Sequence[str]) -> str:
    parts = list(parts)
    return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1]
