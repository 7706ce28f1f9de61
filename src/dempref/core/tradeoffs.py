r"""Trade-offs in a query set: how often two features point opposite ways.

A two-option query trades feature ``i`` against feature ``j`` when both differ
clearly between its options and in opposite directions: the option with more of
``i`` has less of ``j``. With ``Ψ = Φ(ξ_A) - Φ(ξ_B)`` and ``s`` each feature's
spread over the set's trajectories,

.. math:: \mathrm{opposite}_{ij} = \frac{1}{n} \sum_q
    [|Ψ_{qi}| \ge c\, s_i] \, [|Ψ_{qj}| \ge c\, s_j] \, [Ψ_{qi} Ψ_{qj} < 0],

with ``c`` the share of the spread below which a difference counts as similar (the
explanations' :data:`dempref.app.explain.SIMILAR`, 0.15). A set in which a pair of
features never points opposite ways cannot ask how a person weighs one against the
other. ``benchmarks/tradeoffs.py`` reports the shares of every domain.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dempref.errors import InputError
from dempref.util._checks import as_float_array

SIMILAR = 0.15
"""Differences below this share of a feature's spread are not clear."""


def opposite_shares(
    queries: Any, scale: Any = None, *, similar: float = SIMILAR, chunk: int = 65_536
) -> np.ndarray:
    """The share of queries in which each pair of features points opposite ways.

    Args:
        queries: ``(n, 2, d)`` features of two-option queries.
        scale: ``(d,)`` each feature's spread (default: the standard deviation of the
            queries' options).
        similar: differences below ``similar * scale`` are not clear.
        chunk: queries handled at once (memory only; the result does not depend on it).

    Returns:
        ``(d, d)`` symmetric shares in ``[0, 1]``, zero on the diagonal.
    """
    array = as_float_array("queries", queries, ndim=3, shape_hint="(n, 2, d)")
    if array.shape[1] != 2:
        raise InputError(
            f"`queries` must hold two options per query, shape (n, 2, d); got {array.shape}."
        )
    n, _, d = array.shape
    if scale is None:
        scale = array.reshape(-1, d).std(axis=0)
    spread = as_float_array("scale", scale, ndim=1, shape_hint=f"({d},)")
    if spread.shape != (d,):
        raise InputError(f"`scale` must have shape ({d},); got {spread.shape}.")
    counts = np.zeros((d, d))
    for start in range(0, n, chunk):
        difference = array[start : start + chunk, 0] - array[start : start + chunk, 1]
        clear = np.abs(difference) >= similar * spread
        up = (clear & (difference > 0)).astype(np.float64)
        down = (clear & (difference < 0)).astype(np.float64)
        counts += up.T @ down + down.T @ up
    return counts / max(n, 1)
