r"""Samplers of a Gaussian prior times a likelihood, vectorized over chains.

:func:`elliptical_slice` is the sampler of the GP reward. The target is written
as a Gaussian *reference* :math:`N(v; m, P^{-1})` times a ratio
:math:`\exp(\ell(v))`. Each step draws an auxiliary reference sample
:math:`\nu \sim N(0, P^{-1})` and a slice level :math:`\ell(v) + \log u`, then
searches the ellipse :math:`m + (v - m) \cos\theta + \nu \sin\theta` for a point
above the level, shrinking the bracket of :math:`\theta` towards 0 (the current
state) after each rejection. There is no step size to tune and every step ends
at an accepted point. With the prior as the reference (:meth:`Gaussian.standard`,
:math:`\ell` the log likelihood) this is the plain elliptical slice sampler;
with a Gaussian approximation of the posterior as the reference,
:math:`\ell = \log(\text{prior} \times \text{likelihood}) - \log(\text{reference})`
is nearly flat and the ellipses follow the posterior's shape, which is what
keeps the sampler mixing once answers pin the reward down in tens of
directions out of hundreds (``benchmarks/gp_sampler.py``).

All chains advance together: every shrink evaluates the ratio once for the
chains still searching, so a step costs a few vectorized evaluations.

:func:`random_walk_metropolis` is the baseline that does *not* mix in ``D = 200``:
its proposal scale must shrink like :math:`1/\sqrt D` times the posterior's
narrowest width to be accepted, so it needs of the order of ``D`` steps per
independent draw.

References:
    Murray, Adams, MacKay, *Elliptical slice sampling*, AISTATS 2010.
    Nishihara, Murray, Adams, *Parallel MCMC with generalized elliptical slice
    sampling*, JMLR 2014 (a fitted reference distribution in place of the prior).
    Roberts, Gelman, Gilks, *Weak convergence and optimal scaling of random walk
    Metropolis algorithms*, Ann. Appl. Probab. 1997.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

LogLikelihood = Callable[[np.ndarray], np.ndarray]
"""States ``(C, D)`` -> log likelihoods (or log density ratios) ``(C,)``."""

MAX_SHRINKS = 200
"""Bracket shrinks after which a chain keeps its state (the bracket is then ~2^-200 wide)."""


@dataclass(frozen=True)
class Gaussian:
    """The reference ``N(mean, P^{-1})`` of elliptical slice sampling.

    Attributes:
        mean: ``(D,)``.
        precision_cholesky: ``(D, D)`` lower-triangular ``L`` with ``P = L L^T``, or
            ``None`` for the identity.
    """

    mean: np.ndarray
    precision_cholesky: np.ndarray | None = None

    @classmethod
    def standard(cls, d: int) -> Gaussian:
        """``N(0, I_d)``."""
        return cls(np.zeros(d))

    @classmethod
    def from_precision(cls, mean: np.ndarray, precision: np.ndarray) -> Gaussian:
        """``N(mean, precision^{-1})`` for a symmetric positive-definite ``(D, D)`` precision."""
        return cls(np.asarray(mean, dtype=np.float64), np.linalg.cholesky(precision))

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` draws ``(n, D)`` of the zero-mean part ``N(0, P^{-1})``."""
        noise = rng.standard_normal((n, len(self.mean)))
        if self.precision_cholesky is None:
            return noise
        from scipy.linalg import solve_triangular  # here: importing dempref needs no SciPy

        # x = L^{-T} e has covariance (L L^T)^{-1}.
        return solve_triangular(self.precision_cholesky, noise.T, lower=True, trans="T").T

    def log_density(self, states: np.ndarray) -> np.ndarray:
        """Unnormalized log density ``(C,)`` of states ``(C, D)``."""
        centred = states - self.mean
        if self.precision_cholesky is not None:
            centred = centred @ self.precision_cholesky
        return -0.5 * np.einsum("cd,cd->c", centred, centred)


@dataclass(frozen=True)
class Trace:
    """Draws of several chains.

    Attributes:
        draws: ``(n_chains, n_draws, D)`` kept states.
        state: ``(n_chains, D)`` the last states.
        log_likelihood: ``(n_chains,)`` log likelihood (or ratio) of the last states.
        evaluations: likelihood evaluations per chain and step (mean).
        acceptance_rate: fraction of accepted proposals (random-walk MH), or
            1 (every slice step ends at an accepted point).
    """

    draws: np.ndarray
    state: np.ndarray
    log_likelihood: np.ndarray
    evaluations: float
    acceptance_rate: float = 1.0


def elliptical_slice_step(
    log_likelihood: LogLikelihood,
    state: np.ndarray,
    log_lik: np.ndarray,
    rng: np.random.Generator,
    reference: Gaussian | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One elliptical slice step of every chain.

    Args:
        log_likelihood: ``(C', D) -> (C',)``, the log of target / reference, called on
            the chains still searching.
        state: ``(C, D)`` current states.
        log_lik: ``(C,)`` their values (finite).
        rng: randomness.
        reference: the Gaussian reference; default ``N(0, I)``.

    Returns:
        ``(state, log_lik, evaluations)``: the new states ``(C, D)``, their values
        ``(C,)`` and the evaluations of each chain ``(C,)``.
    """
    n_chains = len(state)
    reference = reference or Gaussian.standard(state.shape[1])
    nu = reference.sample(n_chains, rng)
    offset = state - reference.mean
    level = log_lik + np.log(rng.random(n_chains))
    theta = rng.uniform(0.0, 2.0 * np.pi, n_chains)
    low, high = theta - 2.0 * np.pi, theta.copy()
    new_state, new_log_lik = state.copy(), log_lik.copy()
    evaluations = np.zeros(n_chains, dtype=np.int64)
    searching = np.arange(n_chains)
    for _ in range(MAX_SHRINKS):
        if not len(searching):
            break
        angle = theta[searching, None]
        proposal = (
            reference.mean + offset[searching] * np.cos(angle) + nu[searching] * np.sin(angle)
        )
        values = log_likelihood(proposal)
        evaluations[searching] += 1
        above = values > level[searching]
        done = searching[above]
        new_state[done] = proposal[above]
        new_log_lik[done] = values[above]
        searching = searching[~above]
        t = theta[searching]
        low[searching] = np.where(t < 0, t, low[searching])
        high[searching] = np.where(t < 0, high[searching], t)
        theta[searching] = rng.uniform(low[searching], high[searching])
    return new_state, new_log_lik, evaluations


def elliptical_slice(
    log_likelihood: LogLikelihood,
    init: np.ndarray,
    *,
    burn_in: int,
    n_draws: int,
    thin: int,
    rng: np.random.Generator,
    reference: Gaussian | None = None,
) -> Trace:
    """Run elliptical slice sampling from ``init`` ``(C, D)``.

    The target is ``reference(v) * exp(log_likelihood(v))`` (default reference
    ``N(0, I)``: ``log_likelihood`` is then the log likelihood under a standard-normal
    prior). Keeps every ``thin``-th state after ``burn_in`` steps, ``n_draws`` per chain.
    ``init`` must have finite values.
    """
    state = np.array(init, dtype=np.float64)
    log_lik = log_likelihood(state)
    n_steps = burn_in + thin * n_draws
    draws = np.empty((len(state), n_draws, state.shape[1]))
    total = 0
    for step in range(n_steps):
        state, log_lik, evaluations = elliptical_slice_step(
            log_likelihood, state, log_lik, rng, reference
        )
        total += int(evaluations.sum())
        kept = step - burn_in
        if kept >= 0 and kept % thin == thin - 1:
            draws[:, kept // thin] = state
    per_step = total / max(1, n_steps * len(state))
    return Trace(draws, state, log_lik, per_step)


def random_walk_metropolis(
    log_likelihood: LogLikelihood,
    init: np.ndarray,
    *,
    burn_in: int,
    n_draws: int,
    thin: int,
    rng: np.random.Generator,
    scale: float = 0.1,
    target_acceptance: float = 0.234,
) -> Trace:
    """Gaussian random-walk Metropolis–Hastings on the ``N(0, I)`` prior times the likelihood.

    The baseline: one likelihood evaluation per step, the proposal scale adapted
    during burn-in towards ``target_acceptance`` (the optimal rate in many
    dimensions) and frozen afterwards.
    """
    state = np.array(init, dtype=np.float64)

    def log_density(x: np.ndarray) -> np.ndarray:
        return log_likelihood(x) - 0.5 * np.einsum("cd,cd->c", x, x)

    log_p = log_density(state)
    n_steps = burn_in + thin * n_draws
    draws = np.empty((len(state), n_draws, state.shape[1]))
    accepted = window = 0
    for step in range(n_steps):
        proposal = state + scale * rng.standard_normal(state.shape)
        log_p_new = log_density(proposal)
        accept = np.log(rng.random(len(state))) < log_p_new - log_p
        state = np.where(accept[:, None], proposal, state)
        log_p = np.where(accept, log_p_new, log_p)
        kept = step - burn_in
        if kept < 0:
            window += int(accept.sum())
            if (step + 1) % 25 == 0:
                rate = window / (25 * len(state))
                scale *= float(np.exp(np.clip(2.0 * (rate - target_acceptance), -1.0, 1.0)))
                window = 0
            continue
        accepted += int(accept.sum())
        if kept % thin == thin - 1:
            draws[:, kept // thin] = state
    rate = accepted / max(1, (n_steps - burn_in) * len(state))
    return Trace(draws, state, log_likelihood(state), 1.0, rate)
