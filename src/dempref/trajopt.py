r"""Trajectory optimization: the trajectory a reward prefers, over a domain's parameter box.

:func:`optimize_trajectory` solves

.. math:: \max_{\theta \in [\ell, u]} \; w \cdot \Phi(\theta)

over a domain's trajectory parameters ``θ`` (initial-state values and chunked
controls, see :mod:`dempref.domains.base`). This is "what the robot would do"
under weights ``w``, and the demonstrations of a simulated user (the MPC
demonstrations of the DemPref paper's demonstration experiments,
``max_Λ ω*·Φ(Λ)``). :func:`best_in_set` is the discrete alternative: the best
trajectories of a given set (the "best-in-set" demonstration).

Two searches, both in one shape: a random batch of ``n_random`` trajectories
is evaluated first (one :meth:`~dempref.domains.base.Domain.batch_features`
call), then ``n_restarts`` local searches start from its best members (half
of them) and from other, uniformly random, members (the rest):

* ``"lbfgsb"``: SciPy's L-BFGS-B within the box. The gradient is a central
  finite difference whose ``2p`` perturbed points are rolled out with the
  centre in **one** ``batch_features`` call (one-sided at a bound). For the
  vectorized NumPy domains (LDS, Driver) this costs about as much as one
  rollout, where SciPy's own finite differences would roll out ``2p + 1``
  trajectories one by one.
* ``"cmaes"``: CMA-ES (Hansen's (μ/μ_w, λ) evolution strategy with rank-μ
  update and cumulative step-size adaptation), gradient-free, for domains
  whose features are not smooth in the parameters (Tosser: contacts; Lunar
  Lander: episodes end early, the engines fire past thresholds; Fetch). On
  Tosser, finite-difference L-BFGS-B barely improved continuous queries on
  their random starting queries, where CMA-ES raised the information gain by
  ~0.1 bit at the same budget (3 seeds, 2,000 rollouts). The box is normalized to
  ``[0, 1]^p`` and points outside it are mirrored back in; each generation of
  ``λ = 4 + ⌊3 ln p⌋`` points is one ``batch_features`` call.
* ``"auto"`` (default): ``"cmaes"`` for domains that are not smooth
  (:attr:`Domain.smooth` is false), ``"lbfgsb"`` for the rest.

The evaluation budget counts rolled-out trajectories and is never exceeded:
``max_evaluations`` (default :data:`DEFAULT_MAX_EVALUATIONS` = 20,000) covers
the random batch and every restart. An L-BFGS-B restart may spend an even
share of what is left (one slow restart cannot starve the others); a CMA-ES
restart may spend all that is left, and ends when it converges, stagnates or
reaches ``maxiter`` generations. Measured on 2 busy shared cores: LDS ~0.3 s
(the budget binds), Driver 0.6–2 s (L-BFGS-B converges first), Lunar Lander
~37 s for the default (~7,000 rollouts: the CMA-ES restarts stagnate first)
and 10–20 s with ``max_evaluations=2_000``, Tosser 25–30 s with 2,000 and
Fetch ~27 s with 500. Pass a small ``max_evaluations`` for the slow domains. The best
trajectory *evaluated* anywhere (random batch, line-search and
finite-difference points included) is returned, so the result is never worse
than the random batch. Everything is seed-deterministic.

While searching, BLAS is held to one thread when ``threadpoolctl`` is
installed: OpenBLAS's worker threads made SciPy's L-BFGS-B up to 50 times
slower on a busy machine (set ``OPENBLAS_NUM_THREADS=1`` otherwise).

References:
    Bıyık, Losey, Palan, Landolfi, Shevchuk, Sadigh. *Learning Reward Functions
    from Diverse Sources of Human Feedback: Optimally Integrating
    Demonstrations and Preferences*, IJRR 2022: demonstrations by MPC
    (Experiments, H1–H2) and the appendix *Comparison of Information Gain and
    Volume Removal without Query Space Discretization*.
    Byrd, Lu, Nocedal, Zhu. *A limited memory algorithm for bound constrained
    optimization*, SIAM J. Sci. Comput., 1995 (L-BFGS-B).
    Hansen. *The CMA Evolution Strategy: A Tutorial*, arXiv:1604.00772, 2016.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import minimize

try:
    from threadpoolctl import threadpool_limits
except ImportError:  # optional; without it BLAS keeps its default threads
    threadpool_limits = None

from dempref._checks import as_float_array, check_choice, check_positive_int
from dempref.domains.base import Domain
from dempref.errors import InputError
from dempref.seeding import RngLike, as_generator

METHODS = ("auto", "lbfgsb", "cmaes")
"""Search methods of :func:`optimize_trajectory` and :func:`dempref.continuous.optimize_query`."""

DEFAULT_MAX_EVALUATIONS = 20_000
"""Default budget of rolled-out trajectories per optimization."""

PHYSICS_MAX_EVALUATIONS = 2_000
"""A practical budget for domains that are not smooth (simulated physics, ~10-30 s)."""


def budget_for(domain: Domain) -> int:
    """The default rollout budget for ``domain``: smaller for physics simulations."""
    return DEFAULT_MAX_EVALUATIONS if domain.smooth else PHYSICS_MAX_EVALUATIONS


FD_STEP = 1e-5
"""Default finite-difference step, as a fraction of each parameter's range."""

CMAES_SIGMA = 0.3
"""Initial CMA-ES step size, as a fraction of each parameter's range."""

_CMAES_TOLX = 1e-7  # a restart ends once every search axis is this small (normalized box)


# ----- the shared machinery (also used by dempref.continuous) -------------------------------
class _BudgetExhausted(Exception):
    """Raised inside an objective when the evaluation allowance is spent."""


class _Tracker:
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
            raise _BudgetExhausted
        self.spent += n_rollouts

    def record(self, points: np.ndarray, values: np.ndarray) -> None:
        """Remember the best of ``points`` ``(n, D)`` with ``values`` ``(n,)``."""
        finite = np.where(np.isfinite(values), values, -np.inf)
        best = int(np.argmax(finite))
        if finite[best] > self.best_value or self.best_point is None:
            self.best_value = float(finite[best])
            self.best_point = np.array(points[best], dtype=np.float64)


def _stencil(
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


def _gradient(values_plus: np.ndarray, values_minus: np.ndarray, span: np.ndarray) -> np.ndarray:
    """Finite-difference gradient ``(D,)``; 0 along fixed coordinates."""
    return np.divide(values_plus - values_minus, span, out=np.zeros_like(span), where=span > 0)


def _single_blas_thread() -> contextlib.AbstractContextManager:
    """Limit BLAS to one thread while searching, when ``threadpoolctl`` is installed.

    The searches make thousands of tiny BLAS calls (SciPy's L-BFGS-B, small
    matrix products); OpenBLAS's worker threads then cost far more than they
    save, and on a busy machine made L-BFGS-B ~50 times slower (1.4 ms instead
    of 0.03 ms per iteration, 2 cores). ``OPENBLAS_NUM_THREADS=1`` does the same.
    """
    if threadpool_limits is None:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def _run_lbfgsb(
    value_and_gradient: Callable[[np.ndarray], tuple[float, np.ndarray]],
    start: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    maxiter: int,
) -> None:
    """Maximize from ``start`` with L-BFGS-B; results live in the caller's tracker."""

    def negative(x: np.ndarray) -> tuple[float, np.ndarray]:
        value, gradient = value_and_gradient(np.clip(x, low, high))
        if not np.isfinite(value):
            return np.inf, np.zeros_like(x)
        return -value, -gradient

    try:
        minimize(
            negative,
            start,
            jac=True,
            method="L-BFGS-B",
            bounds=list(zip(low, high, strict=True)),
            options={"maxiter": maxiter},
        )
    except _BudgetExhausted:
        pass


def _reflect(u: np.ndarray) -> np.ndarray:
    """Mirror points of the normalized box's periodic extension back into ``[0, 1]``."""
    return 1.0 - np.abs(np.mod(u, 2.0) - 1.0)


def _run_cmaes(
    values: Callable[[np.ndarray], np.ndarray],
    start: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    maxiter: int,
    rng: np.random.Generator,
    sigma0: float = CMAES_SIGMA,
) -> None:
    """Maximize from ``start`` with CMA-ES (Hansen 2016, Table 1 defaults); results live in
    the caller's tracker. ``values`` maps points ``(n, D)`` to values ``(n,)``."""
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
        candidates[:, free] = low[free] + _reflect(mean + sigma * steps) * width[free]
        try:
            fitness = values(candidates)
        except _BudgetExhausted:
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


def _starts(
    points: np.ndarray,
    values: np.ndarray,
    n_restarts: int,
    draw: Callable[[int], np.ndarray],
    rng: np.random.Generator,
) -> list[np.ndarray]:
    """Starting points: the best half of the restarts from the random batch's best points,
    the rest from its other members (uniformly random points), topped up by ``draw(n)``."""
    order = np.argsort(-np.where(np.isfinite(values), values, -np.inf), kind="stable")
    n_best = min((n_restarts + 1) // 2, len(order))
    rest = order[n_best:]
    n_rest = min(n_restarts - n_best, len(rest))
    picked = np.concatenate([order[:n_best], rng.choice(rest, size=n_rest, replace=False)])
    starts = [points[i] for i in picked.astype(np.int64)]
    if len(starts) < n_restarts:
        starts.extend(draw(n_restarts - len(starts)))
    return starts


def _resolve_method(domain: Domain, method: str) -> str:
    """``"lbfgsb"`` or ``"cmaes"`` for ``method`` on ``domain``."""
    check_choice("method", method, METHODS)
    if method != "auto":
        return method
    return "lbfgsb" if domain.smooth else "cmaes"


def _search(
    tracker: _Tracker,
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
    """
    with _single_blas_thread():
        for i, start in enumerate(starts):
            if method == "lbfgsb":
                share = (tracker.budget - tracker.spent) // (len(starts) - i)
                tracker.limit = tracker.spent + share
                _run_lbfgsb(value_and_gradient, start, low, high, maxiter)
            else:
                tracker.limit = tracker.budget
                _run_cmaes(values, start, low, high, maxiter, rng)
            if tracker.spent + tracker.rollouts_per_point > tracker.budget:
                break
    tracker.limit = tracker.budget


def _check_search_args(
    n_restarts: int,
    maxiter: int,
    max_evaluations: int | None,
    n_random: int | None,
    fd_step: float,
) -> int:
    """Validate the shared search arguments; return the budget."""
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


# ----- trajectories -------------------------------------------------------------------------
@dataclass(frozen=True)
class OptimizedTrajectory:
    """The result of :func:`optimize_trajectory`.

    Attributes:
        params: ``(n_params,)`` the best parameters found, inside the box.
        features: ``(d,)`` their features.
        reward: ``weights · features``.
        n_evaluations: trajectories rolled out by the search.
        method: ``"lbfgsb"`` or ``"cmaes"``, the search that ran.
    """

    params: np.ndarray
    features: np.ndarray
    reward: float
    n_evaluations: int
    method: str


def check_weights(weights: Any, d: int) -> np.ndarray:
    """Return reward ``weights`` as a ``(d,)`` float array, or raise :class:`InputError`."""
    array = as_float_array("weights", weights, ndim=1, shape_hint=f"({d},)")
    if array.shape != (d,):
        raise InputError(
            f"`weights` must hold one weight per feature, shape ({d},); got shape {array.shape}."
        )
    return array


def optimize_trajectory(
    domain: Domain,
    weights: Any,
    *,
    n_restarts: int = 8,
    method: str = "auto",
    maxiter: int = 200,
    max_evaluations: int | None = DEFAULT_MAX_EVALUATIONS,
    n_random: int | None = None,
    fd_step: float = FD_STEP,
    rng: RngLike = None,
) -> OptimizedTrajectory:
    r"""The trajectory of ``domain`` maximizing the reward ``weights · Φ(params)``.

    .. math:: \theta^* = \arg\max_{\theta \in [\ell, u]} w \cdot \Phi(\theta)

    A random batch of ``n_random`` parameter vectors is evaluated, then
    ``n_restarts`` local searches (L-BFGS-B with batched finite differences,
    or CMA-ES) start from its best and from random members; see the module
    docstring for the methods and the budget.

    Args:
        domain: the domain whose parameter box is searched.
        weights: ``(d,)`` reward weights.
        n_restarts: local searches (0: the best of the random batch).
        method: ``"auto"``, ``"lbfgsb"`` or ``"cmaes"``.
        maxiter: iterations (L-BFGS-B) or generations (CMA-ES) per restart.
        max_evaluations: the most trajectories rolled out in all
            (``None``: :data:`DEFAULT_MAX_EVALUATIONS`); it is never exceeded.
        n_random: size of the random batch; default a tenth of the budget, at
            most 1,000 (cheap for the vectorized domains, and more restarts
            land in the best basin of multi-modal rewards such as Driver's).
        fd_step: finite-difference step as a fraction of each parameter's range.
        rng: Generator or seed; the same seed gives the same result.

    Returns:
        An :class:`OptimizedTrajectory` with ``params`` ``(n_params,)`` and
        ``features`` ``(d,)``.

    Raises:
        InputError: if ``weights`` is not ``(d,)`` or an argument is out of range.
    """
    w = check_weights(weights, domain.d)
    budget = _check_search_args(n_restarts, maxiter, max_evaluations, n_random, fd_step)
    resolved = _resolve_method(domain, method)
    generator = as_generator(rng)
    low, high = domain.bounds
    step = fd_step * (high - low)
    tracker = _Tracker(budget, rollouts_per_point=1)

    def values(points: np.ndarray) -> np.ndarray:
        tracker.charge(len(points))
        rewards = domain.batch_features(points) @ w
        tracker.record(points, rewards)
        return rewards

    def value_and_gradient(x: np.ndarray) -> tuple[float, np.ndarray]:
        plus, minus, span = _stencil(x, low, high, step)
        rewards = values(np.vstack([x[None], plus, minus]))
        n = len(x)
        return float(rewards[0]), _gradient(rewards[1 : n + 1], rewards[n + 1 :], span)

    n_batch = min(1_000, max(1, budget // 10)) if n_random is None else min(n_random, budget)
    batch = domain.sample_params(n_batch, rng=generator)
    batch_rewards = values(batch)
    starts = _starts(
        batch,
        batch_rewards,
        n_restarts,
        lambda n: domain.sample_params(n, rng=generator),
        generator,
    )
    _search(
        tracker,
        starts,
        low,
        high,
        method=resolved,
        maxiter=maxiter,
        rng=generator,
        values=values,
        value_and_gradient=value_and_gradient,
    )
    params = np.clip(tracker.best_point, low, high)
    features = domain.batch_features(params[None])[0]
    return OptimizedTrajectory(
        params=params,
        features=features,
        reward=float(features @ w),
        n_evaluations=tracker.spent,
        method=resolved,
    )


def best_in_set(features: Any, weights: Any, n: int = 1) -> np.ndarray:
    """Indices of the ``n`` trajectories of a set with the highest reward, best first.

    The "best-in-set" demonstration of a simulated user; ties go to the lower index.

    Args:
        features: ``(N, d)`` trajectory features.
        weights: ``(d,)`` reward weights.
        n: how many, ``1 <= n <= N``.

    Returns:
        ``(n,)`` int64 indices into ``features``.

    Raises:
        InputError: for features that are not ``(N, d)``, weights that are not
            ``(d,)``, or ``n`` outside ``1 .. N``.
    """
    array = as_float_array("features", features, ndim=2, shape_hint="(n_trajectories, d)")
    w = check_weights(weights, array.shape[1])
    check_positive_int("n", n)
    if n > len(array):
        raise InputError(f"`n` must be at most the {len(array)} trajectories of the set; got {n}.")
    return np.argsort(-(array @ w), kind="stable")[:n].astype(np.int64)
