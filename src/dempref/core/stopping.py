r"""Query costs and the optimal-stopping rule (Theorem 3 of the DemPref paper).

A cost function maps candidate queries ``(n, K, d)`` to costs ``(n,)``; one
whose class sets ``depends_on_features = False`` (a constant) spares the query
search from reading each chunk's features when a fused kernel scores them. The
learner maximizes ``objective(Q) - c(Q)`` and stops when that maximum is
negative: by Theorem 3 this is optimal for information gain. The formulas
are in ``docs/model.md``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from dempref.errors import InputError
from dempref.util._checks import check_choice, check_nonnegative

CostFunction = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class ConstantCost:
    r"""Query-independent cost :math:`c(Q) = \varepsilon`."""

    epsilon: float = 0.0
    depends_on_features: ClassVar[bool] = False
    """The search need not read the features of a chunk to cost it."""

    def __post_init__(self) -> None:
        check_nonnegative("cost", self.epsilon)

    def __call__(self, features: np.ndarray) -> np.ndarray:
        """Costs ``(n,)`` of queries ``(n, K, d)``."""
        return np.full(len(features), self.epsilon, dtype=features.dtype)


@dataclass(frozen=True)
class InterpretabilityCost:
    r"""Query-dependent cost favouring queries that differ in one feature.

    With :math:`\Psi = \Phi(\xi_1) - \Phi(\xi_2)` and
    :math:`i^* = \arg\max_i |\Psi_i|`,
    :math:`c(Q) = \varepsilon + (\max_{j \ne i^*} |\Psi_j| - |\Psi_{i^*}|) / s`:
    cheap when one feature clearly dominates the difference. Two-option
    queries only.

    With ``scale`` :math:`s = 1` this is the paper's cost, in feature units.
    Information gain is in bits (at most ``log2 3`` for a weak query), so with
    features of order one that cost swamps it: the best query is then the one
    with the largest single-feature gap, whatever the belief. A ``scale`` of,
    for example, the typical largest gap of the query set puts the
    interpretability term on the scale of one bit per typical gap.
    """

    epsilon: float = 0.0
    scale: float = 1.0
    depends_on_features: ClassVar[bool] = True

    def __post_init__(self) -> None:
        check_nonnegative("cost", self.epsilon)
        if not np.isfinite(self.scale) or self.scale <= 0:
            raise InputError(f"`scale` must be a finite number > 0; got {self.scale!r}.")

    def __call__(self, features: np.ndarray) -> np.ndarray:
        """Costs ``(n,)`` of queries ``(n, 2, d)``."""
        if features.shape[1] != 2:
            raise InputError(
                f"the interpretability cost is defined for two-option queries; got K = "
                f"{features.shape[1]}."
            )
        gaps = np.abs(features[:, 0, :] - features[:, 1, :])
        if gaps.shape[1] == 1:
            return self.epsilon - gaps[:, 0] / self.scale
        top_two = -np.partition(-gaps, 1, axis=1)[:, :2]
        return self.epsilon + (top_two[:, 1] - top_two[:, 0]) / self.scale


COSTS = {"constant": ConstantCost, "interpretability": InterpretabilityCost}
"""Cost kinds by CLI name."""


def make_cost(kind: str, epsilon: float, *, scale: float | None = None) -> CostFunction:
    """Return the cost ``kind`` (``constant`` or ``interpretability``) with ``epsilon``
    (and, for the interpretability cost, the ``scale`` of its feature gaps)."""
    check_choice("cost_kind", kind, COSTS)
    if scale is None:
        return COSTS[kind](epsilon)
    if kind != "interpretability":
        raise InputError(f"`scale` applies to the interpretability cost, not to {kind!r}.")
    return InterpretabilityCost(epsilon, scale)


def typical_gap(features: np.ndarray) -> float:
    """The median over queries ``(n, 2, d)`` of the largest single-feature gap
    ``max_i |Psi_i|``: a ``scale`` for :class:`InterpretabilityCost`."""
    gaps = np.abs(features[:, 0, :] - features[:, 1, :]).max(axis=1)
    value = float(np.median(gaps))
    if not value > 0:
        raise InputError("the queries' options do not differ; no gap to scale the cost by.")
    return value


def should_stop(best_objective: float) -> bool:
    """Theorem 3: stop iff the best ``objective - cost`` over all queries is negative."""
    return bool(best_objective < 0)
