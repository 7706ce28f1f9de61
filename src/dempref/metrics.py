r"""Evaluation metrics."""

from __future__ import annotations

from typing import Any

import numpy as np

from dempref._checks import as_float_array
from dempref.errors import InputError


def alignment(true_weights: Any, samples: Any) -> float:
    r"""Mean cosine similarity between the true weights and the belief samples.

    .. math:: m = \frac{1}{M} \sum_{\bar w \in \Omega}
        \frac{w^* \cdot \bar w}{\lVert w^* \rVert \lVert \bar w \rVert}

    Args:
        true_weights: ``(d,)``.
        samples: ``(M, d)`` weight samples (or a :class:`BeliefSamples`).

    Returns:
        A number in ``[-1, 1]``; 1 means every sample points along ``w*``.
    """
    weights = getattr(samples, "weights", samples)
    w_true = as_float_array("true_weights", true_weights, ndim=1, shape_hint="(d,)")
    w = as_float_array("samples", weights, ndim=2, shape_hint="(M, d)")
    if w.shape[1] != len(w_true):
        raise InputError(f"samples have d = {w.shape[1]} but true_weights has {len(w_true)}.")
    norm_true = np.linalg.norm(w_true)
    if norm_true == 0:
        raise InputError("`true_weights` must not be the zero vector.")
    norms = np.linalg.norm(w, axis=1)
    cosines = np.divide(w @ w_true, norms * norm_true, out=np.zeros(len(w)), where=norms > 0)
    return float(cosines.mean())
