r"""The optimizer core of trajectory optimization and continuous queries.

Maximizes an objective over a box ``[low, high]`` of parameters by restarts
of a local search, under a budget of rolled-out trajectories:

* :func:`run_lbfgsb`: SciPy's L-BFGS-B within the box, with a gradient from
  :func:`fd_stencil` and :func:`fd_gradient` (central finite differences,
  one-sided at a bound), whose points the caller evaluates in one batch.
* :func:`run_cmaes`: CMA-ES (Hansen's (μ/μ_w, λ) evolution strategy with
  rank-μ update and cumulative step-size adaptation), gradient-free, on the
  box normalized to ``[0, 1]^p`` with points outside mirrored back in.

:func:`run_restarts` runs one search per start (:func:`restart_points`: the
best of a random batch and random others) and shares the budget between
them. The objective charges every evaluation to a :class:`Tracker`, which
keeps the best point evaluated anywhere and raises :class:`BudgetExhausted`
rather than exceed the budget; the searches stop there. The searches return
nothing: the result is the tracker's best point.

:func:`dempref.domains.trajopt.optimize_trajectory` (a trajectory's reward) and
:func:`dempref.queries.continuous.optimize_query` (a query's acquisition value) build
their objectives on this.

References:
    Byrd, Lu, Nocedal, Zhu. *A limited memory algorithm for bound constrained
    optimization*, SIAM J. Sci. Comput., 1995 (L-BFGS-B).
    Hansen. *The CMA Evolution Strategy: A Tutorial*, arXiv:1604.00772, 2016.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable

import numpy as np

try:
    from threadpoolctl import threadpool_limits
except ImportError:  # optional; without it BLAS keeps its default threads
    threadpool_limits = None

from dempref.domains.base import Domain
from dempref.errors import InputError
from dempref.util._checks import check_choice, check_positive_int

METHODS = ("auto", "lbfgsb", "cmaes")
"""Search methods: ``"auto"`` (:func:`resolve_method`), ``"lbfgsb"`` or ``"cmaes"``."""

DEFAULT_MAX_EVALUATIONS = 20_000
"""Default budget of rolled-out trajectories per optimization (:func:`check_search_arguments`)."""

FD_STEP = 1e-5
"""Default finite-difference step, as a fraction of each parameter's range."""

CMAES_SIGMA = 0.3
"""Initial CMA-ES step size, as a fraction of each parameter's range."""

_CMAES_TOLX = 1e-7  # a restart ends once every search axis is this small (normalized box)


class BudgetExhausted(Exception):
    """Raised by :meth:`Tracker.charge` inside an objective when the allowance is spent;
    the searches catch it and stop."""


class Tracker:
    """The best point evaluated so far and the trajectories rolled out, under a budget.

    Args:
        budget: the most trajectories that may be rolled out in total.
        rollouts_per_point: trajectories rolled out per evaluated point (1 for
            a trajectory, ``K`` for a query).
    """

    def __init__(self, budget: int, rollouts_per_point: int) -> None:
        self.budget = budget
        self.rollouts_per_point = rollouts_per_point
        self.limit = budget
        self.spent = 0
        self.best_point: np.ndarray | None = None
        self.best_value = -np.inf

    def affordable(self) -> int:
        """How many more points fit within the current limit."""
        return max(0, (self.limit - self.spent) // self.rollouts_per_point)

    def charge(self, n_points: int) -> None:
        """Account for evaluating ``n_points`` points, or raise if they do not fit."""
        self.charge_rollouts(n_points * self.rollouts_per_point)

    def charge_rollouts(self, n_rollouts: int) -> None:
        """Account for ``n_rollouts`` trajectories, or raise if they do not fit."""
        if self.spent + n_rollouts > self.limit:
            raise BudgetExhausted
        self.spent += n_rollouts

    def record(self, points: np.ndarray, values: np.ndarray) -> None:
        """Remember the best of ``points`` ``(n, D)`` with ``values`` ``(n,)``."""
        finite = np.where(np.isfinite(values), values, -np.inf)
        best = int(np.argmax(finite))
        if finite[best] > self.best_value or self.best_point is None:
            self.best_value = float(finite[best])
            self.best_point = np.array(points[best], dtype=np.float64)


def fd_stencil(
    x: np.ndarray, low: np.ndarray, high: np.ndarray, step: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Finite-difference points of ``x`` ``(D,)`` within the box.

    Returns:
        ``plus`` and ``minus`` ``(D, D)`` (row ``i`` moves coordinate ``i`` up or
        down by ``step[i]``, clipped to the box: one-sided at a bound) and the
        distances ``span`` ``(D,)`` between them (0 for a fixed coordinate).
    """
    eye = np.eye(len(x))
    up = np.minimum(x + step, high)
    down = np.maximum(x - step, low)
    plus = x + eye * (up - x)
    minus = x + eye * (down - x)
    return plus, minus, up - down


def fd_gradient(values_plus: np.ndarray, values_minus: np.ndarray, span: np.ndarray) -> np.ndarray:
    """Finite-difference gradient ``(D,)`` from the values at the points of
    :func:`fd_stencil`; 0 along fixed coordinates.

    Args:
        values_plus: ``(D,)`` objective values at ``plus``.
        values_minus: ``(D,)`` objective values at ``minus``.
        span: ``(D,)`` distances between ``plus`` and ``minus``.
    """
    return np.divide(values_plus - values_minus, span, out=np.zeros_like(span), where=span > 0)


def single_blas_thread() -> contextlib.AbstractContextManager:
    """Limit BLAS to one thread while searching, when ``threadpoolctl`` is installed.

    The searches make thousands of tiny BLAS calls (SciPy's L-BFGS-B, small
    matrix products); OpenBLAS's worker threads then cost far more than they
    save, and on a busy machine made L-BFGS-B ~50 times slower (1.4 ms instead
    of 0.03 ms per iteration, 2 cores). ``OPENBLAS_NUM_THREADS=1`` does the same.
    """
    if threadpool_limits is None:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def run_lbfgsb(
    value_and_gradient: Callable[[np.ndarray], tuple[float, np.ndarray]],
    start: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    maxiter: int,
) -> None:
    """Maximize from ``start`` with L-BFGS-B within the box; the result is the tracker's.

    Args:
        value_and_gradient: ``x`` ``(D,)`` -> ``(value, gradient (D,))``; it charges
            its evaluations to the caller's :class:`Tracker`, and the search stops
            when that raises :class:`BudgetExhausted`. A non-finite value counts
            as the worst.
        start: ``(D,)`` starting point inside the box.
        low, high: ``(D,)`` bounds of the box.
        maxiter: L-BFGS-B iterations at most.
    """

    def negative(x: np.ndarray) -> tuple[float, np.ndarray]:
        value, gradient = value_and_gradient(np.clip(x, low, high))
        if not np.isfinite(value):
            return np.inf, np.zeros_like(x)
        return -value, -gradient

    from scipy.optimize import minimize  # here, not at import: the CLI starts without SciPy

    try:
        minimize(
            negative,
            start,
            jac=True,
            method="L-BFGS-B",
            bounds=list(zip(low, high, strict=True)),
            options={"maxiter": maxiter},
        )
    except BudgetExhausted:
        pass


def reflect(u: np.ndarray) -> np.ndarray:
    """Mirror points of the normalized box's periodic extension back into ``[0, 1]``."""
    return 1.0 - np.abs(np.mod(u, 2.0) - 1.0)


def run_cmaes(
    values: Callable[[np.ndarray], np.ndarray],
    start: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    maxiter: int,
    rng: np.random.Generator,
    sigma0: float = CMAES_SIGMA,
) -> None:
    """Maximize from ``start`` with CMA-ES (Hansen 2016, Table 1 defaults); the result is
    the tracker's.

    Args:
        values: points ``(n, D)`` -> values ``(n,)``; it charges its evaluations to
            the caller's :class:`Tracker`, and the search stops when that raises
            :class:`BudgetExhausted`.
        start: ``(D,)`` starting point (the mean of the first generation).
        low, high: ``(D,)`` bounds of the box; coordinates with ``low == high``
            stay fixed.
        maxiter: generations at most; a restart also ends when every search axis
            is below ``1e-7`` of the box or no better point came for
            ``20 + 30 D / λ`` generations.
        rng: the Generator of the search's steps.
        sigma0: initial step size, a fraction of each parameter's range.
    """
    width = high - low
    free = width > 0
    n_dim = int(free.sum())
    if n_dim == 0:
        return
    lam = 4 + int(3 * np.log(n_dim))
    mu = lam // 2
    weights = np.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
    weights /= weights.sum()
    mueff = 1.0 / np.sum(weights**2)
    cc = (4 + mueff / n_dim) / (n_dim + 4 + 2 * mueff / n_dim)
    cs = (mueff + 2) / (n_dim + mueff + 5)
    c1 = 2 / ((n_dim + 1.3) ** 2 + mueff)
    cmu = min(1 - c1, 2 * (mueff - 2 + 1 / mueff) / ((n_dim + 2) ** 2 + mueff))
    damps = 1 + 2 * max(0.0, np.sqrt((mueff - 1) / (n_dim + 1)) - 1) + cs
    chi_n = np.sqrt(n_dim) * (1 - 1 / (4 * n_dim) + 1 / (21 * n_dim**2))

    mean = (start[free] - low[free]) / width[free]
    sigma = sigma0
    path_c, path_s = np.zeros(n_dim), np.zeros(n_dim)
    axes, scales = np.eye(n_dim), np.ones(n_dim)
    cov = np.eye(n_dim)
    point = start.copy()
    patience = 20 + int(30 * n_dim / lam)
    best, since_best = -np.inf, 0
    for generation in range(maxiter):
        steps = (rng.standard_normal((lam, n_dim)) * scales) @ axes.T
        candidates = np.repeat(point[None], lam, axis=0)
        candidates[:, free] = low[free] + reflect(mean + sigma * steps) * width[free]
        try:
            fitness = values(candidates)
        except BudgetExhausted:
            return
        fitness = np.where(np.isfinite(fitness), fitness, -np.inf)
        order = np.argsort(-fitness, kind="stable")
        if fitness[order[0]] > best + 1e-9 * max(1.0, abs(best)):
            best, since_best = fitness[order[0]], 0
        else:
            since_best += 1
        chosen = steps[order[:mu]]
        step_w = weights @ chosen
        mean = mean + sigma * step_w
        path_s = (1 - cs) * path_s + np.sqrt(cs * (2 - cs) * mueff) * (
            axes @ ((axes.T @ step_w) / scales)
        )
        norm_s = np.linalg.norm(path_s)
        h_sigma = norm_s / np.sqrt(1 - (1 - cs) ** (2 * (generation + 1))) / chi_n < 1.4 + 2 / (
            n_dim + 1
        )
        path_c = (1 - cc) * path_c + h_sigma * np.sqrt(cc * (2 - cc) * mueff) * step_w
        cov = (
            (1 - c1 - cmu) * cov
            + c1 * (np.outer(path_c, path_c) + (1 - h_sigma) * cc * (2 - cc) * cov)
            + cmu * (chosen.T * weights) @ chosen
        )
        # The period of the mirrored box is 2: a larger step is plain random search.
        sigma = min(sigma * np.exp((cs / damps) * (norm_s / chi_n - 1)), 1.0)
        eigenvalues, axes = np.linalg.eigh((cov + cov.T) / 2)
        scales = np.sqrt(np.maximum(eigenvalues, 1e-20))
        if sigma * scales.max() < _CMAES_TOLX or since_best > patience:
            return


def restart_points(
    points: np.ndarray,
    values: np.ndarray,
    n_restarts: int,
    draw: Callable[[int], np.ndarray],
    rng: np.random.Generator,
) -> list[np.ndarray]:
    """Starting points: the best half of the restarts from the random batch's best points,
    the rest from its other members (uniformly random points), topped up by ``draw(n)``.

    Args:
        points: ``(n, D)`` the random batch.
        values: ``(n,)`` their objective values (non-finite counts as the worst).
        n_restarts: how many starting points.
        draw: ``n`` -> ``(n, D)`` more random points, when the batch is too small.
        rng: the Generator that picks the random members.

    Returns:
        ``n_restarts`` points ``(D,)``, best first.
    """
    order = np.argsort(-np.where(np.isfinite(values), values, -np.inf), kind="stable")
    n_best = min((n_restarts + 1) // 2, len(order))
    rest = order[n_best:]
    n_rest = min(n_restarts - n_best, len(rest))
    picked = np.concatenate([order[:n_best], rng.choice(rest, size=n_rest, replace=False)])
    starts = [points[i] for i in picked.astype(np.int64)]
    if len(starts) < n_restarts:
        starts.extend(draw(n_restarts - len(starts)))
    return starts


def resolve_method(domain: Domain, method: str) -> str:
    """``"lbfgsb"`` or ``"cmaes"`` for ``method`` on ``domain``: ``"auto"`` is L-BFGS-B
    where :attr:`Domain.smooth` is true, CMA-ES elsewhere.

    Raises:
        InputError: for a method not in :data:`METHODS`.
    """
    check_choice("method", method, METHODS)
    if method != "auto":
        return method
    return "lbfgsb" if domain.smooth else "cmaes"


def run_restarts(
    tracker: Tracker,
    starts: list[np.ndarray],
    low: np.ndarray,
    high: np.ndarray,
    *,
    method: str,
    maxiter: int,
    rng: np.random.Generator,
    values: Callable[[np.ndarray], np.ndarray],
    value_and_gradient: Callable[[np.ndarray], tuple[float, np.ndarray]],
) -> None:
    """Run one local search per start until the budget is spent.

    L-BFGS-B restarts converge quickly; each may use an even share of what is
    left, so that one slow restart cannot starve the others. A CMA-ES restart
    needs many generations: it may use all that is left and ends when it
    converges or stagnates (no better point for ``20 + 30 D / λ`` generations),
    or after ``maxiter`` generations, as in Hansen's restart strategies.

    Args:
        tracker: the budget, charged by ``values`` and ``value_and_gradient``;
            its best point is the result.
        starts: ``(D,)`` starting points (:func:`restart_points`).
        low, high: ``(D,)`` bounds of the box.
        method: ``"lbfgsb"`` (uses ``value_and_gradient``) or ``"cmaes"`` (uses
            ``values``), as :func:`resolve_method` gives.
        maxiter: iterations or generations per restart.
        rng: the Generator of CMA-ES's steps.
        values: points ``(n, D)`` -> values ``(n,)``.
        value_and_gradient: ``x`` ``(D,)`` -> ``(value, gradient (D,))``.
    """
    with single_blas_thread():
        for i, start in enumerate(starts):
            if method == "lbfgsb":
                share = (tracker.budget - tracker.spent) // (len(starts) - i)
                tracker.limit = tracker.spent + share
                run_lbfgsb(value_and_gradient, start, low, high, maxiter)
            else:
                tracker.limit = tracker.budget
                run_cmaes(values, start, low, high, maxiter, rng)
            if tracker.spent + tracker.rollouts_per_point > tracker.budget:
                break
    tracker.limit = tracker.budget


def check_search_arguments(
    n_restarts: int,
    maxiter: int,
    max_evaluations: int | None,
    n_random: int | None,
    fd_step: float,
) -> int:
    """Validate the arguments shared by the searches; return the budget
    (``max_evaluations``, or :data:`DEFAULT_MAX_EVALUATIONS` for ``None``).

    Raises:
        InputError: for a negative ``n_restarts``, ``maxiter``, ``n_random`` or
            ``max_evaluations`` below 1, or ``fd_step`` outside ``(0, 0.5)``.
    """
    check_positive_int("n_restarts", n_restarts, minimum=0)
    check_positive_int("maxiter", maxiter)
    if n_random is not None:
        check_positive_int("n_random", n_random)
    if not (isinstance(fd_step, int | float) and np.isfinite(fd_step) and 0 < fd_step < 0.5):
        raise InputError(
            f"`fd_step` must be a fraction of each parameter's range in (0, 0.5); got {fd_step!r}."
        )
    if max_evaluations is None:
        return DEFAULT_MAX_EVALUATIONS
    return check_positive_int("max_evaluations", max_evaluations)
