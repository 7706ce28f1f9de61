r"""The objective of one query selection: acquisition value minus cost under one belief.

.. math:: J(Q) = f(Q; \Omega) - c(Q)

with ``f`` the acquisition function (information gain, eq. (IG2) of the
DemPref paper, volume removal, eq. (VR2), ...) over the belief samples
``Ω`` and ``c`` the query's cost. An :class:`Objective` binds the samples,
the choice model, the acquisition and the cost, and does once, when it is
made, what every candidate shares: the acquisition's per-selection context
(its random draws, for Thompson sampling, and its per-belief arrays), the
samples in the dtypes the scan reads, and the parameters of the fused kernels
(:mod:`dempref.core.kernels`). Every query source (a discrete set, its K-tuples,
continuous optimization, batch selection) maximizes the same objective, so the
values do not depend on the chunking, the threads or the source.

Random selection has no values to maximize: it is not an objective but a
strategy of its own (``select_random`` of a query source).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from dempref.core.acquisition import Acquisition
from dempref.core.belief import BeliefSamples
from dempref.core.choice import ChoiceModel
from dempref.core.kernels import BeliefParams, FusedScorer, belief_params, covers, fused_scorer
from dempref.core.stopping import ConstantCost, CostFunction
from dempref.errors import InputError
from dempref.util.seeding import RngLike, as_generator


@dataclass(frozen=True)
class Selection:
    """The chosen query.

    Attributes:
        index: index of the query in its source.
        value: its acquisition value (bits for information gain; 0 for a
            random pick).
        cost: its cost.
        objective: ``value - cost``, the quantity maximized.
    """

    index: int
    value: float
    cost: float
    objective: float


class Objective:
    r"""Acquisition value minus cost of queries, bound to one belief; eq. (IG2) or (VR2)
    minus :math:`c(Q)`.

    Calling it on features ``(n, K, d)`` gives the objectives ``(n,)`` in the
    features' dtype; :meth:`values` and :meth:`costs` give the two terms.

    Args:
        samples: belief samples, weights ``(M, d)``.
        choice: the human choice model.
        acquisition: the acquisition function (not the random baseline, which
            has no values: use a source's ``select_random``).
        cost: cost of queries ``(n, K, d) -> (n,)``; ``None``: zero.
        rng: randomness of acquisitions that draw once per selection
            (Thompson sampling); drawn here, so the values do not depend on
            how the candidates are chunked.

    Raises:
        InputError: if ``samples`` are not belief samples or ``acquisition``
            is the random baseline.
    """

    def __init__(
        self,
        samples: BeliefSamples,
        choice: ChoiceModel,
        acquisition: Acquisition,
        cost: CostFunction | None = None,
        *,
        rng: RngLike = None,
    ) -> None:
        weights = getattr(samples, "weights", None)
        if not isinstance(weights, np.ndarray) or weights.ndim != 2:
            raise InputError(
                "`samples` must be a BeliefSamples (e.g. `learner.samples` or "
                f"`belief.sample()`); got {type(samples).__name__}."
            )
        if not isinstance(acquisition, Acquisition):
            raise InputError(
                f"`acquisition` must be an Acquisition (e.g. get_acquisition('information')); "
                f"got {acquisition!r}. Random selection is a strategy of its own "
                "(dempref.core.strategies.RandomQuery)."
            )
        self.samples = samples
        self.choice = choice
        self.acquisition = acquisition
        self.cost: CostFunction = cost or ConstantCost(0.0)
        self.context: Any = acquisition.context(samples, as_generator(rng))
        self._inputs: dict[np.dtype, tuple[np.ndarray, dict[str, np.ndarray]]] = {}

    @property
    def d(self) -> int:
        """Feature dimension of the belief."""
        return self.samples.weights.shape[1]

    @property
    def costs_depend_on_features(self) -> bool:
        """Whether the cost reads the features (a constant does not)."""
        return getattr(self.cost, "depends_on_features", True)

    def __call__(self, features: np.ndarray) -> np.ndarray:
        """Objectives ``value - cost``, ``(n,)``, of queries ``features`` ``(n, K, d)``."""
        return self.values(features) - self.cost(features)

    def values(self, features: np.ndarray) -> np.ndarray:
        """Acquisition values ``(n,)`` of queries ``(n, K, d)``, in the features' dtype."""
        p = log_p = None
        if self.acquisition.needs_probabilities:
            p, log_p = self.answer_probabilities(features)
        return self.acquisition.values(p, log_p, features, self.context)

    def costs(self, features: np.ndarray) -> np.ndarray:
        """Costs ``(n,)`` of queries ``(n, K, d)``."""
        return self.cost(features)

    def answer_probabilities(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(p, log_p)``, each ``(M, n, A)``, of queries ``(n, K, d)`` under the samples."""
        weights, params = self._samples_as(features.dtype)
        log_p = self.choice.log_probs(weights, features, **params)
        return np.exp(log_p), log_p

    def _samples_as(self, dtype: np.dtype) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The weights and learned choice parameters in ``dtype``, cast once per dtype."""
        key = np.dtype(dtype)
        inputs = self._inputs.get(key)
        if inputs is None:  # threads racing here store equal arrays
            inputs = (
                self.samples.weights.astype(key, copy=False),
                {k: v.astype(key) for k, v in self.samples.choice_params().items()},
            )
            self._inputs[key] = inputs
        return inputs

    @cached_property
    def _kernel_params(self) -> BeliefParams:
        return belief_params(self.samples, self.choice)

    def fused_scorer(self, query_set: Any, *, kernel: str = "auto") -> FusedScorer | None:
        """A fused kernel's scorer of ``query_set`` under this belief, or ``None`` for the
        NumPy path; see :func:`dempref.core.kernels.fused_scorer` for ``kernel``."""
        return fused_scorer(
            query_set,
            self.samples,
            self.choice,
            self.acquisition,
            kernel=kernel,
            params=self._kernel_params if self._may_fuse else None,
        )

    @property
    def _may_fuse(self) -> bool:
        """Whether a kernel may apply, so that its parameters are worth computing."""
        return covers(self.choice, self.acquisition)
