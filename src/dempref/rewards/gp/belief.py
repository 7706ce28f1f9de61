r"""The belief over the weights ``v`` of a GP reward: a Gaussian prior, elliptical slice sampling.

With random features ``z`` (:mod:`dempref.rewards.gp.features`) the reward is
``f(xi) = v . z(Phi(xi))`` and the belief is

.. math::
    b(v) \propto N(v; 0, I_D) \prod_{\xi_D} \frac{\exp(\beta_D f(\xi_D))}
        {\exp(\beta_D f(\xi_D)) + \sum_{\xi \in S} \exp(\beta_D f(\xi))}
        \prod_j P(q_j \mid Q_j, v)

over ``z``-features of the demonstrations, of the trajectory set ``S`` and of the
answered queries: the likelihood is :class:`dempref.core.belief.Belief`'s (inclusive or
normalized demonstrations; strict, weak or ranking answers), only the prior differs.
A learned ``beta_D`` (``learn=("beta_demo",)``, uniform on ``[0, beta_demo_max]``) is
sampled as ``u ~ N(0, 1)`` with ``beta_D = beta_demo_max Phi(u)`` (``Phi`` the normal
distribution function), which has exactly that uniform prior, so the state ``(v, u)``
keeps a standard-normal prior and the same sampler draws it. Samples are
drawn by elliptical slice sampling (:mod:`dempref.rewards.gp.sampler`) whose reference is a
Gaussian with the posterior's curvature at the chains' mean (a Laplace-style fit that
the sampler then corrects exactly), all chains at once, warm-started from the previous
samples when ``init`` is given.

Belief samples keep the axis order ``(n_samples, D)``; :class:`~dempref.core.belief.BeliefSamples`
``weights`` are the ``v``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr, ndtri
from threadpoolctl import threadpool_limits

from dempref.core.belief import DEMO_LIKELIHOODS, Belief, BeliefSamples, SamplerSettings
from dempref.core.choice import ChoiceModel
from dempref.errors import InputError
from dempref.rewards.gp.sampler import Gaussian, Trace, elliptical_slice
from dempref.util._checks import as_float_array
from dempref.util.diagnostics import Diagnostic, effective_sample_size
from dempref.util.seeding import RngLike, as_generator

GP_SAMPLER = SamplerSettings(n_samples=100, n_chains=100, burn_in=9, thin=1)
"""Default settings of the GP belief's sampler (``proposal_scale`` and ``adapt`` unused):
one sample per chain after 10 steps.

Warm-started from the previous samples, each chain needs few steps to absorb one more
answer: over 20 answers on a D = 200 posterior this kept the posterior-mean reward within
about 0.1 posterior standard deviations of a long reference run (what 100 independent
draws give), at about a third of the time of 50 chains x 30 steps
(``benchmarks/gp_sampler.py``).
"""

COLD_BURN_IN = 200
"""Least burn-in of a cold start (no ``init``): chains drawn from the prior must first
reach the posterior of the demonstrations and answers."""


@dataclass(frozen=True, eq=False)
class GaussianBelief(Belief):
    """The posterior over GP-reward weights ``v`` ``(D,)`` with prior ``N(0, I_D)``.

    The same interface as :class:`~dempref.core.belief.Belief` (``with_demonstrations``,
    ``with_answer``, ``sample``, ``log_posterior``) on ``z``-features of dimension
    ``d = D``. Demonstrations use the inclusive or the normalized likelihood over
    ``demo_normalizer`` (the paper's unnormalized term has no maximum under a Gaussian
    prior's scale and is refused). Of the human-model parameters only the
    demonstrations' ``beta_D`` can be learned (``learn=("beta_demo",)``); the answers'
    ``delta`` and ``beta`` are fixed. The sampled state is ``v``, then ``u`` of a learned
    ``beta_D = beta_demo_max Phi(u)`` while there are demonstrations.
    """

    def __post_init__(self) -> None:
        if set(self.learn) - {"beta_demo"}:
            raise InputError(
                "a GP reward's belief does not learn the answers' delta or beta; got "
                f"learn={self.learn!r}. Fix delta and beta (only 'beta_demo' can be "
                "learned), or use the linear reward."
            )
        if self.demo_likelihood is None:
            object.__setattr__(self, "demo_likelihood", DEMO_LIKELIHOODS[0])
        if self.demo_likelihood == "paper":
            raise InputError(
                "a GP reward weighs demonstrations by a likelihood over a trajectory set "
                "(inclusive or normalized); demo_likelihood='paper' is for linear rewards."
            )
        super().__post_init__()

    def _split(self, state: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        weights = state[:, : self.d]
        if not self.learned:
            return weights, {}
        return weights, {"beta_demo": self.beta_demo_max * ndtr(state[:, self.d])}

    def log_posterior(self, state: np.ndarray) -> np.ndarray:
        """Unnormalized log posterior of states ``(C, D)`` (or ``(C, D + 1)`` with a learned
        ``beta_D``'s ``u``) -> ``(C,)``, with the standard-normal prior of the state."""
        weights, params = self._split(state)
        return self.log_likelihood(weights, params) - 0.5 * np.einsum("cd,cd->c", state, state)

    def sample(
        self,
        settings: SamplerSettings | None = None,
        *,
        rng: RngLike = None,
        init: BeliefSamples | np.ndarray | None = None,
    ) -> BeliefSamples:
        """Draw samples by elliptical slice sampling around a Gaussian approximation.

        The reference of the sampler is :meth:`gaussian_approximation` at the mean of
        the starting states (a warm start: the previous samples), so each ellipse
        follows the posterior's shape; a cold start (from the prior) runs at least
        :data:`COLD_BURN_IN` steps and fits the reference again halfway through them.

        Args:
            settings: ``n_samples``, ``n_chains``, ``burn_in`` and ``thin``
                (default :data:`GP_SAMPLER`).
            rng: Generator or seed.
            init: starting states, e.g. the previous samples (a warm start); default
                draws from the prior.

        Returns:
            :class:`~dempref.core.belief.BeliefSamples`: ``weights`` ``(n_samples, D)``,
            ``acceptance_rate`` 1 (every slice step ends at an accepted point), ``ess``
            and diagnostics (ratio evaluations per step as info).
        """
        settings = settings or GP_SAMPLER
        generator = as_generator(rng)
        state = self._initial_states(settings.n_chains, init, generator)
        burn_in = settings.burn_in
        # Many small products (C x D by D x N): BLAS threads cost more than they save.
        with threadpool_limits(limits=1, user_api="blas"):
            if init is None:
                warm_up = max(burn_in, COLD_BURN_IN) // 2
                state = self._slice(state, warm_up, 0, settings.thin, generator).state
                burn_in = max(burn_in, COLD_BURN_IN) - warm_up
            trace = self._slice(
                state, burn_in, settings.n_samples // settings.n_chains, settings.thin, generator
            )
        ess = min(effective_sample_size(trace.draws[..., : self.d]), float(settings.n_samples))
        diagnostics = [
            Diagnostic(
                "evaluations",
                "info",
                f"{trace.evaluations:.1f} likelihood evaluations per slice step",
            )
        ]
        if ess < settings.n_samples / 4:
            diagnostics.append(
                Diagnostic(
                    "ess",
                    "warning",
                    f"effective sample size {ess:.0f} is below a quarter of the "
                    f"{settings.n_samples} samples; raise `thin` or `burn_in`",
                )
            )
        weights, params = self._split(trace.draws.reshape(-1, self.n_dim))
        return BeliefSamples(
            weights=weights.copy(),
            beta_demo=params.get("beta_demo"),
            acceptance_rate=trace.acceptance_rate,
            ess=float(ess),
            diagnostics=tuple(diagnostics),
        )

    def _slice(
        self,
        state: np.ndarray,
        burn_in: int,
        n_draws: int,
        thin: int,
        rng: np.random.Generator,
    ) -> Trace:
        """Elliptical slice sampling from ``state`` with the reference fitted at its mean."""
        reference = self.gaussian_approximation(state.mean(axis=0))

        def log_ratio(v: np.ndarray) -> np.ndarray:
            return self.log_posterior(v) - reference.log_density(v)

        return elliptical_slice(
            log_ratio, state, burn_in=burn_in, n_draws=n_draws, thin=thin, rng=rng,
            reference=reference,
        )  # fmt: skip

    def gaussian_approximation(self, mean: np.ndarray) -> Gaussian:
        r"""A Gaussian ``N(mean, P^{-1})`` with the posterior's curvature at ``mean`` ``(D,)``
        (``(D + 1,)`` with a learned ``beta_D``: its ``u`` gets precision 1, the prior's,
        and the curvature in ``v`` is taken at ``beta_D`` of the mean's ``u``).

        ``P = I + sum_j Z_j^T H_j Z_j + beta_D^2 sum_l Cov_{S_l}[z]``: the prior's
        precision; for each answer, its query's features ``Z_j`` ``(K, D)`` around
        ``H_j``, minus the Hessian of the answer's log-probability in the ``K`` option
        rewards (by central differences of the choice model, so every model works); and
        for each demonstration ``l`` the covariance of ``z`` over its alternatives ``S_l``
        under the Boltzmann weights of ``beta_D f`` (``S_l`` is the normalizing set, with
        the demonstration itself for the inclusive likelihood). Every term is positive
        semidefinite for the strict, weak and ranking models (their log-probabilities are
        concave in the rewards), so ``P >= I``; eigenvalues below 1 (rounding) are raised
        to 1. The sampler only uses it as its reference: a poor fit costs speed, not
        correctness.
        """
        full = np.asarray(mean, dtype=np.float64)
        centre = full[: self.d]
        beta_demo = self.beta_demo
        if self.learned:
            beta_demo = float(self.beta_demo_max * ndtr(full[self.d]))
        precision = np.eye(self.d)
        if self.n_answers:
            rewards = self.queries @ centre  # (n, K)
            curvature = -_answer_hessians(self.choice, rewards, self.answers)  # (n, K, K)
            precision += np.einsum("nkd,nkl,nle->de", self.queries, curvature, self.queries)
        if len(self.demonstrations) and beta_demo > 0:
            # Each demonstration's set of alternatives: S, and for the inclusive
            # likelihood the demonstration itself.
            sets = (
                [np.vstack([self.demo_normalizer, z[None]]) for z in self.demonstrations]
                if self.demo_likelihood == "inclusive"
                else [self.demo_normalizer] * len(self.demonstrations)
            )
            for alternatives in sets:
                precision += beta_demo**2 * _boltzmann_covariance(
                    alternatives, beta_demo * alternatives @ centre
                )
        values, vectors = np.linalg.eigh(precision)
        precision = (vectors * np.maximum(values, 1.0)) @ vectors.T
        if self.learned:
            block = np.eye(self.n_dim)
            block[: self.d, : self.d] = precision
            precision = block
        return Gaussian.from_precision(full, precision)

    def _initial_states(
        self, n_chains: int, init: BeliefSamples | np.ndarray | None, rng: np.random.Generator
    ) -> np.ndarray:
        if init is None:
            return rng.standard_normal((n_chains, self.n_dim))
        if isinstance(init, BeliefSamples):
            columns = [init.weights]
            if self.learned:
                learned = init.beta_demo
                u = (
                    ndtri(np.clip(learned / self.beta_demo_max, 1e-12, 1 - 1e-12))
                    if learned is not None
                    else rng.standard_normal(init.n_samples)  # from its prior
                )
                columns.append(u[:, None])
            init = np.concatenate(columns, axis=1)
        array = as_float_array("init", init, ndim=2, shape_hint=f"(n, {self.n_dim})")
        if array.shape[1] != self.n_dim:
            raise InputError(f"`init` must have {self.n_dim} columns; got {array.shape[1]}.")
        pick = rng.choice(len(array), size=n_chains, replace=len(array) < n_chains)
        return array[pick].copy()


def _boltzmann_covariance(features: np.ndarray, logits: np.ndarray) -> np.ndarray:
    """Covariance ``(D, D)`` of ``features`` ``(N, D)`` under the weights ``softmax(logits)``."""
    weights = np.exp(logits - logits.max())
    weights /= weights.sum()
    average = weights @ features
    return (features * weights[:, None]).T @ features - np.outer(average, average)


HESSIAN_STEP = 1e-4
"""Step, in reward units, of the central differences of :func:`_answer_hessians`."""


def _answer_hessians(choice: ChoiceModel, rewards: np.ndarray, answers: np.ndarray) -> np.ndarray:
    """Hessians ``(n, K, K)`` of each answer's log-probability in its query's option rewards
    ``(n, K)``, by central differences (a choice model scores one feature of weight 1 as
    the rewards themselves)."""
    n, k = rewards.shape
    rows = np.arange(n)

    def log_p(r: np.ndarray) -> np.ndarray:
        return choice.log_probs(np.ones((1, 1)), r[..., None])[0][rows, answers]

    h = HESSIAN_STEP
    steps = np.eye(k) * h
    centre = log_p(rewards)
    hessians = np.empty((n, k, k))
    for i in range(k):
        hessians[:, i, i] = (
            log_p(rewards + steps[i]) - 2 * centre + log_p(rewards - steps[i])
        ) / h**2
        for j in range(i + 1, k):
            cross = (
                log_p(rewards + steps[i] + steps[j])
                - log_p(rewards + steps[i] - steps[j])
                - log_p(rewards - steps[i] + steps[j])
                + log_p(rewards - steps[i] - steps[j])
            ) / (4 * h**2)
            hessians[:, i, j] = hessians[:, j, i] = cross
    return hessians
