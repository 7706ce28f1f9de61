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

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from dempref.domains.base import Domain
from dempref.domains.optimize import (
    DEFAULT_MAX_EVALUATIONS,
    FD_STEP,
    Tracker,
    check_search_arguments,
    fd_gradient,
    fd_stencil,
    resolve_method,
    restart_points,
    run_restarts,
)
from dempref.errors import InputError
from dempref.util._checks import as_float_array, check_positive_int
from dempref.util.seeding import RngLike, as_generator

PHYSICS_MAX_EVALUATIONS = 2_000
"""A practical budget for domains that are not smooth (simulated physics, ~10-30 s)."""


def budget_for(domain: Domain) -> int:
    """The default rollout budget for ``domain``: smaller for physics simulations."""
    return DEFAULT_MAX_EVALUATIONS if domain.smooth else PHYSICS_MAX_EVALUATIONS


# ----- trajectories -------------------------------------------------------------------------
@dataclass(frozen=True)
class OptimizedTrajectory:
    """The result of :func:`optimize_trajectory`.

    Attributes:
        params: ``(n_params,)`` the best parameters found, inside the box.
        features: ``(d,)`` their features.
        reward: ``weights · features`` (or the ``reward`` function's value).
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


def _reward_of_features(
    weights: Any, reward: Callable[[np.ndarray], np.ndarray] | None, d: int
) -> Callable[[np.ndarray], np.ndarray]:
    """Features ``(n, d)`` -> rewards ``(n,)``: ``weights · Φ``, or ``reward``, whichever
    was given (exactly one)."""
    if (weights is not None) == (reward is not None):
        given = "both" if weights is not None else "neither"
        raise InputError(
            f"give exactly one of `weights` ((d,) reward weights) and `reward` (a function "
            f"of features (n, d)); got {given}."
        )
    if weights is not None:
        w = check_weights(weights, d)
        return lambda features: features @ w
    if not callable(reward):
        raise InputError(f"`reward` must be a function of features (n, d); got {reward!r}.")

    def checked(features: np.ndarray) -> np.ndarray:
        values = np.asarray(reward(features), dtype=np.float64)
        if values.shape != (len(features),) or not np.all(np.isfinite(values)):
            raise InputError(
                f"`reward` must give one finite reward per trajectory, shape "
                f"({len(features)},); got shape {values.shape}."
            )
        return values

    return checked


def optimize_trajectory(
    domain: Domain,
    weights: Any = None,
    *,
    reward: Callable[[np.ndarray], np.ndarray] | None = None,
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

    or, with ``reward`` instead of ``weights``, any reward of the features
    :math:`r(\Phi(\theta))` (a nonlinear reward's posterior mean, say).

    A random batch of ``n_random`` parameter vectors is evaluated, then
    ``n_restarts`` local searches (L-BFGS-B with batched finite differences,
    or CMA-ES) start from its best and from random members; see the module
    docstring for the methods and the budget.

    Args:
        domain: the domain whose parameter box is searched.
        weights: ``(d,)`` reward weights (or None, with ``reward``).
        reward: instead of ``weights``: features ``(n, d)`` -> rewards ``(n,)``.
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
    of_features = _reward_of_features(weights, reward, domain.d)
    budget = check_search_arguments(n_restarts, maxiter, max_evaluations, n_random, fd_step)
    resolved = resolve_method(domain, method)
    generator = as_generator(rng)
    low, high = domain.bounds
    step = fd_step * (high - low)
    tracker = Tracker(budget, rollouts_per_point=1)

    def values(points: np.ndarray) -> np.ndarray:
        tracker.charge(len(points))
        rewards = of_features(domain.batch_features(points))
        tracker.record(points, rewards)
        return rewards

    def value_and_gradient(x: np.ndarray) -> tuple[float, np.ndarray]:
        plus, minus, span = fd_stencil(x, low, high, step)
        rewards = values(np.vstack([x[None], plus, minus]))
        n = len(x)
        return float(rewards[0]), fd_gradient(rewards[1 : n + 1], rewards[n + 1 :], span)

    n_batch = min(1_000, max(1, budget // 10)) if n_random is None else min(n_random, budget)
    batch = domain.sample_params(n_batch, rng=generator)
    batch_rewards = values(batch)
    starts = restart_points(
        batch,
        batch_rewards,
        n_restarts,
        lambda n: domain.sample_params(n, rng=generator),
        generator,
    )
    run_restarts(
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
        reward=float(of_features(features[None])[0]),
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


# ----- the authors' demonstration procedures ---------------------------------------------------
AUTHORS_RESTART_MAXFUN = 1_000
"""Objective evaluations per restart of :func:`restarted_lbfgsb` (the authors')."""

AUTHORS_RESTART_MAXITER = 100
"""Iterations per restart of :func:`restarted_lbfgsb` (the authors')."""


def restarted_lbfgsb(
    domain: Domain,
    weights: Any,
    *,
    n_restarts: int = 100,
    maxfun: int = AUTHORS_RESTART_MAXFUN,
    maxiter: int = AUTHORS_RESTART_MAXITER,
    rng: RngLike = None,
    on_restart: Callable[[int, int], None] | None = None,
    same_if_cast_to: Any = None,
) -> OptimizedTrajectory:
    r"""The authors' open-loop demonstration search: L-BFGS-B from random starts.

    ``n_restarts`` times, a start is drawn uniformly in the parameter box and SciPy's
    L-BFGS-B minimizes :math:`-\hat w \cdot \Phi(\theta)`, :math:`\hat w = w / \lVert w
    \rVert`, with SciPy's own forward finite differences (step ``1e-8``), at most
    ``maxfun`` evaluations and ``maxiter`` iterations; the restart ending lowest wins.
    On simulated physics such a gradient is mostly zero or a jump, so most restarts
    stop after one or two iterations: the search is close to the best of
    ``n_restarts`` random trajectories, as the authors' was.

    Rollouts are one at a time. With ``same_if_cast_to``, parameters that are equal
    once cast to that dtype are taken to give the same features, and a value is
    remembered by the cast parameters instead of rolled out again. That holds for a
    Gymnasium domain whose features read only the observations: it casts the actions
    to its ``action_dtype`` (float32 for Box2D) before stepping. Most
    finite-difference steps of ``1e-8`` vanish in that cast, so the search is several
    times faster and its result identical.

    Args:
        domain: the domain whose parameters are searched.
        weights: ``(d,)`` reward weights (any norm, not 0).
        n_restarts: random starts.
        maxfun, maxiter: SciPy's limits per restart.
        rng: Generator or seed of the starts.
        on_restart: called as ``on_restart(done, n_restarts)`` after each restart.
        same_if_cast_to: a dtype (e.g. ``np.float32``) such that parameters equal once
            cast to it give the same features (see above); None: every point is
            rolled out.

    Returns:
        An :class:`OptimizedTrajectory` (``method`` ``"lbfgsb"``; ``n_evaluations``
        counts the rollouts made).
    """
    from scipy.optimize import minimize

    w = check_weights(weights, domain.d)
    norm = float(np.linalg.norm(w))
    if not np.isfinite(norm) or norm == 0:
        raise InputError(f"`weights` must be finite and not all 0; got {w.tolist()}.")
    w = w / norm
    n_restarts = check_positive_int("n_restarts", n_restarts)
    check_positive_int("maxfun", maxfun)
    check_positive_int("maxiter", maxiter)
    generator = as_generator(rng)
    low, high = domain.bounds
    bounds = list(zip(low, high, strict=True))
    cast = np.dtype(np.float64 if same_if_cast_to is None else same_if_cast_to)
    known: dict[bytes, float] = {}
    spent = 0

    def negative_reward(x: np.ndarray) -> float:
        nonlocal spent
        point = np.clip(x, low, high)
        key = point.astype(cast).tobytes()
        if key not in known:
            spent += 1
            known[key] = -float(domain.batch_features(point[None])[0] @ w)
        return known[key]

    best_x, best_value = None, np.inf
    for done in range(1, n_restarts + 1):
        start = domain.sample_params(1, rng=generator)[0]
        result = minimize(
            negative_reward,
            start,
            method="L-BFGS-B",
            bounds=bounds,
            options={"maxfun": maxfun, "maxiter": maxiter},
        )
        if result.fun < best_value:
            best_x, best_value = np.clip(result.x, low, high), float(result.fun)
        if on_restart is not None:
            on_restart(done, n_restarts)
    features = domain.batch_features(best_x[None])[0]
    return OptimizedTrajectory(
        params=best_x,
        features=features,
        reward=float(features @ check_weights(weights, domain.d)),
        n_evaluations=spent,
        method="lbfgsb",
    )


@dataclass(frozen=True)
class AuthorsDemonstrations:
    """The demonstrations of :func:`authors_demonstrations`.

    Attributes:
        features: ``(L', d)`` their features, ``L' = L`` except where the authors
            used one demonstration whatever ``L`` (Fetch: ``L' = 1``).
        trajectories: their rollouts, one per row of ``features``, or empty when only
            the features are known (Fetch).
        note: what these demonstrations are, in one plain paragraph.
    """

    features: np.ndarray
    trajectories: tuple[Any, ...]
    note: str


def authors_demonstrations(
    domain: Domain,
    true_weights: Any,
    n: int,
    *,
    rng: RngLike = None,
    demonstrate: Callable[[int, np.random.Generator], Any] | None = None,
) -> AuthorsDemonstrations:
    """``n`` demonstrations of a simulated person with ``true_weights``, made as the
    authors' code made them (the ``features="paper"`` Driver, Lunar Lander and Fetch).

    How ``n`` demonstrations are had is the domain's fact
    (:attr:`~dempref.domains.base.Domain.authors_demos`): Driver's planner is
    deterministic, so it runs once and its demonstration is copied ``n`` times; Lunar
    Lander's search runs ``n`` times, demonstration ``i`` from child ``i`` of ``rng``
    (so the first of 3 is the one of 1); Fetch's one recorded demonstration is given
    once whatever ``n``.

    Args:
        domain: a domain with ``features="paper"`` (``make("driver", features="paper")``).
        true_weights: ``(d,)`` the person's weights.
        n: demonstrations asked for (0 gives none).
        rng: Generator or seed of the random searches.
        demonstrate: ``demonstrate(i, generator) -> AuthorsDemo`` instead of
            ``domain.authors_demonstration`` (a cache, say).

    Returns:
        :class:`AuthorsDemonstrations` with ``features`` ``(L', d)``.

    Raises:
        InputError: for a domain without the authors' procedure, weights that are not
            ``(d,)``, or ``n < 0``.
    """
    kind = domain.authors_demos
    if kind is None:
        domain.authors_demonstration(true_weights)  # raises, naming the domain
    weights = check_weights(true_weights, domain.d)
    n = check_positive_int("n", n, minimum=0)
    if n == 0:
        return AuthorsDemonstrations(np.zeros((0, domain.d)), (), domain.authors_demo_note)
    generator = as_generator(rng)
    if demonstrate is None:

        def demonstrate(i: int, child: np.random.Generator) -> Any:
            return domain.authors_demonstration(weights, rng=child)

    if kind == "independent":
        demos = [demonstrate(i, child) for i, child in enumerate(generator.spawn(n))]
    else:
        one = demonstrate(0, generator)
        demos = [one] * (n if kind == "copies" else 1)
    features = np.stack([np.asarray(d.features, dtype=np.float64) for d in demos])
    trajectories = tuple(d.trajectory for d in demos if d.trajectory is not None)
    return AuthorsDemonstrations(features, trajectories, domain.authors_demo_note)
