r"""Fused kernels for the query search, and when they stand in for the NumPy path.

The NumPy path of the search (:func:`dempref.core.search.score`) computes the
``(M, n, A)`` answer probabilities of a chunk, then the acquisition reduces
them: every step a pass over memory and a temporary array. With numba
installed (``pip install "dempref[fast]"``), the four most used scores are
instead computed by fused float32 kernels (:mod:`dempref.core._kernels_numba`)
that read each query's features once and keep everything else in registers:

============  ===============================  ===============================
choice model  acquisitions                     queries
============  ===============================  ===============================
``strict``    ``information``, ``volume``      two options
``weak``      ``information``, ``volume``      two options, ``delta <= 40``
============  ===============================  ===============================

Learned ``beta`` and ``delta`` (one per sample) are covered. Everything else
(rankings, best of ``K > 2``, the other acquisitions), and everything when
numba is missing, runs the NumPy path, which stays the reference: the search
rescores its finalists with it in float64, so the chosen query is the float64
argmax whichever path scanned the set.

The kernels release the GIL and score a contiguous range of queries; the
search spreads ranges over its own pool of threads, as it does for NumPy
chunks, rather than using numba's ``parallel=True``: numba keeps one thread
pool per process whose default layer must not be entered from several
threads at once, and a server runs several selections at once (one per
request). The search's pool keeps ``n_threads`` exact and is shared fairly.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from types import ModuleType
from typing import Any

import numpy as np

from dempref.errors import DependencyNotInstalled, InputError
from dempref.util._checks import check_choice

KERNELS = ("auto", "numba", "numpy")
"""Values of ``kernel``: the fused kernel when one applies, always it, or never."""

COVERED = (
    ("strict", "information"),
    ("strict", "volume"),
    ("weak", "information"),
    ("weak", "volume"),
)
"""``(pair form, fused kernel)`` pairs with a fused kernel (two-option queries): a choice
model covered declares the pair form (``ChoiceModel.pair_form``) and an acquisition the
kernel (``Acquisition.fused_kernel``); names play no part."""


def covers(choice: Any, acquisition: Any) -> bool:
    """Whether a fused kernel computes ``acquisition`` under ``choice`` (by what they
    declare: :data:`COVERED`)."""
    pair = (getattr(choice, "pair_form", None), getattr(acquisition, "fused_kernel", None))
    return pair in COVERED


MAX_DELTA = 40.0
"""Largest ``delta`` of a weak kernel: ``e^{2 delta} - 1`` must stay finite in float32."""


@cache
def _numba_kernels() -> ModuleType | None:
    try:
        from dempref.core import _kernels_numba
    except ImportError:
        return None
    return _kernels_numba


def numba_available() -> bool:
    """Whether the fused kernels can run (numba imports)."""
    return _numba_kernels() is not None


def warm_up() -> bool:
    """Load the fused kernels now, so that the first search of the process does not wait.

    The first fused score of a process imports numba and loads every kernel's
    compiled code (from numba's cache, or compiles it): seconds, which a server
    spends while its first visitor chooses a robot rather than after. Each kernel
    runs once on a two-query set with the argument types the search passes.

    Returns:
        Whether the kernels are available (without numba this does nothing).
    """
    module = _numba_kernels()
    if module is None:
        return False
    from dempref.core.belief import BeliefSamples
    from dempref.core.choice import Strict, Weak

    trajectories = np.array([[0.0, 1.0], [1.0, 0.0], [0.5, 0.5], [1.0, 1.0]])
    pairs = np.array([[0, 1], [2, 3]], dtype=np.int64)
    samples = BeliefSamples(np.array([[0.6, 0.8], [0.8, 0.6]]))
    for choice in (Strict(), Weak()):
        belief = belief_params(samples, choice)
        scorer = FusedScorer(
            module, belief.weak, True, trajectories, pairs, belief.params, belief.params32
        )
        scorer.scan(0, len(pairs))
        scorer.exact(np.arange(len(pairs)))
    return True


def fused_scorer(
    query_set: Any,
    samples: Any,
    choice: Any,
    acquisition: Any,
    *,
    kernel: str = "auto",
    params: BeliefParams | None = None,
) -> FusedScorer | None:
    """A fused scorer of ``query_set`` under ``samples``, or ``None`` for the NumPy path.

    Args:
        query_set: a :class:`~dempref.queries.sets.QuerySet`.
        samples: :class:`~dempref.core.belief.BeliefSamples`, weights ``(M, d)``.
        choice: the choice model.
        acquisition: the :class:`~dempref.core.acquisition.Acquisition`.
        kernel: ``"auto"`` (the kernel when one applies and numba is
            installed), ``"numba"`` (the kernel or an error), ``"numpy"``
            (never the kernel).
        params: the belief's kernel parameters (:func:`belief_params` of
            ``samples`` and ``choice``) when they are already computed.

    Returns:
        The :class:`FusedScorer`, or ``None``.

    Raises:
        DependencyNotInstalled: ``kernel="numba"`` without numba.
        InputError: ``kernel="numba"`` for a case no kernel covers.
    """
    check_choice("kernel", kernel, KERNELS)
    if kernel == "numpy":
        return None
    reason = _not_covered(query_set, samples, choice, acquisition)
    module = _numba_kernels()
    if kernel == "numba":
        if module is None:
            raise DependencyNotInstalled("numba", "fast")
        if reason:
            raise InputError(f"kernel='numba' does not cover this selection: {reason}.")
    if reason or module is None:
        return None
    if params is None:
        params = belief_params(samples, choice)
    return _bind(module, query_set, params, acquisition.fused_kernel == "information")


def _not_covered(query_set: Any, samples: Any, choice: Any, acquisition: Any) -> str:
    """Why no kernel applies ('' if one does)."""
    if not covers(choice, acquisition):
        return (
            f"no fused kernel for {acquisition.name!r} with {choice.name!r} queries "
            f"(covered: {', '.join(f'{a} with {c}' for c, a in COVERED)})"
        )
    if query_set.n_options != 2:
        return f"fused kernels score two-option queries; these have K = {query_set.n_options}"
    weak = choice.pair_form == "weak"
    if weak and float(np.max(_per_sample(samples, choice, "delta"))) > MAX_DELTA:
        return f"delta above {MAX_DELTA:g}"
    return ""


def _per_sample(samples: Any, choice: Any, name: str) -> np.ndarray:
    """``(M,)`` float64 values of ``beta`` or ``delta``: learned ones, else the model's."""
    learned = getattr(samples, name, None)
    if learned is not None:
        return np.asarray(learned, dtype=np.float64)
    return np.full(len(samples.weights), float(getattr(choice, name)))


@dataclass(frozen=True, eq=False)
class FusedScorer:
    """Fused scores of one query set under one set of belief samples.

    :meth:`scan` is the fast float32 pass over the set; :meth:`exact` scores
    chosen queries again in float64 (the C library's ``exp`` and ``log1p``,
    correct to a few ulp), which narrows the finalists of a scan before the
    NumPy reference decides between near-ties. Values are in the
    acquisition's units (bits for information gain).

    Attributes:
        module: the compiled kernels.
        weak: weak queries (else strict).
        information: information gain (else volume removal).
        trajectories: ``(T, d)`` float64 option features.
        pairs: ``(n, 2)`` int64 rows of ``trajectories`` per query, or
            ``None``: query ``q`` is rows ``2q, 2q + 1``.
        params: float64 ``(weights_t, delta, gap, log_gap)``: ``(d, M)``
            ``beta_m w_m`` as columns, and per sample ``delta``,
            ``e^{2 delta} - 1`` and its log (0 where ``delta = 0``).
        params32: the same in float32, for the scan (which still takes the
            float64 weights: it computes the reward gaps in float64).
    """

    module: ModuleType
    weak: bool
    information: bool
    trajectories: np.ndarray
    pairs: np.ndarray | None
    params: tuple[np.ndarray, ...]
    params32: tuple[np.ndarray, ...]

    def scan(self, start: int, stop: int) -> np.ndarray:
        """Float32 values ``(stop - start,)`` of queries ``start .. stop - 1``."""
        out = np.empty(stop - start, dtype=np.float32)
        pairs = self.pairs if self.pairs is not None else _IMPLICIT
        weights_t = self.params[0]  # the reward gaps are computed in float64
        _, *weak_params = self.params32
        if self.weak:
            self.module.weak_pair_scores(
                self.trajectories, pairs, weights_t, *weak_params, start, stop,
                self.information, out,
            )  # fmt: skip
        else:
            self.module.strict_pair_scores(
                self.trajectories, pairs, weights_t, start, stop, self.information, out
            )
        return out

    def exact(self, indices: np.ndarray) -> np.ndarray:
        """Float64 values ``(len(indices),)`` of the queries at ``indices``."""
        index = np.asarray(indices, dtype=np.int64)
        if self.pairs is not None:
            pairs = np.ascontiguousarray(self.pairs[index])
        else:
            pairs = np.stack([2 * index, 2 * index + 1], axis=1)
        out = np.empty(len(index))
        weights_t, *weak_params = self.params
        if self.weak:
            self.module.weak_pair_scores_exact(
                self.trajectories, pairs, weights_t, *weak_params, self.information, out
            )
        else:
            self.module.strict_pair_scores_exact(
                self.trajectories, pairs, weights_t, self.information, out
            )
        return out


_IMPLICIT = np.zeros((0, 2), dtype=np.int64)


@dataclass(frozen=True, eq=False)
class BeliefParams:
    """What a fused kernel reads of one belief, whatever the query set.

    Attributes:
        weak: weak queries (else strict).
        params: float64 ``(weights_t, delta, gap, log_gap)``, as in :class:`FusedScorer`.
        params32: the same in float32.
    """

    weak: bool
    params: tuple[np.ndarray, ...]
    params32: tuple[np.ndarray, ...]


def belief_params(samples: Any, choice: Any) -> BeliefParams:
    """The kernels' parameters of ``samples`` ``(M, d)`` under ``choice``: computed once per
    selection, however many query sets or chunks it scores."""
    beta = _per_sample(samples, choice, "beta")
    weights_t = np.ascontiguousarray(
        (np.asarray(samples.weights, dtype=np.float64) * beta[:, None]).T
    )
    weak = getattr(choice, "pair_form", None) == "weak"
    delta = _per_sample(samples, choice, "delta") if weak else np.zeros(len(beta))
    with np.errstate(over="ignore"):  # delta above MAX_DELTA: no kernel uses these
        gap = np.expm1(2 * delta)
    with np.errstate(divide="ignore"):
        log_gap = np.where(gap > 0, np.log(gap), 0.0)
    params = (weights_t, delta, gap, log_gap)
    return BeliefParams(
        weak, params, tuple(np.ascontiguousarray(a, dtype=np.float32) for a in params)
    )


def _bind(
    module: ModuleType, query_set: Any, belief: BeliefParams, information: bool
) -> FusedScorer:
    features = np.ascontiguousarray(query_set.features, dtype=np.float64)
    if query_set.pairs is not None:
        trajectories = features
        pairs = np.ascontiguousarray(query_set.pairs, dtype=np.int64)
    else:  # query q is rows 2q, 2q + 1 of the flattened (n, 2, d) array: a view, no copy
        trajectories, pairs = features.reshape(-1, query_set.d), None
    return FusedScorer(
        module,
        belief.weak,
        information,
        trajectories,
        pairs,
        belief.params,
        belief.params32,
    )
