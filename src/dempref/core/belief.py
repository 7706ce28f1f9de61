r"""The belief over reward weights, and its Metropolis–Hastings sampler.

The belief is the posterior over reward weights given demonstrations and answers:

.. math::
    b(w) \propto P(w) \; \prod_{\xi_D \in D} P(\xi_D \mid w) \prod_j P(q_j \mid Q_j, w)

with ``P(w)`` uniform on the unit ball ``||w|| <= 1``. Three demonstration
likelihoods (``demo_likelihood``):

- ``"inclusive"`` (the default), the Boltzmann-rational demonstrator who chose
  the demonstration among a known set of trajectories ``S`` and the
  demonstration itself: ``P(xi_D | w) = exp(beta_D R(xi_D)) / (exp(beta_D
  R(xi_D)) + sum_{xi in S} exp(beta_D R(xi)))``. A demonstration says "this
  beats the alternatives"; the term is at most 1, so a demonstration that beats
  every alternative under ``w`` is as likely as it can be, however far it beats
  them (it says which way is better, not how much).
- ``"normalized"``, the same over ``S`` alone: ``exp(beta_D R(xi_D)) / sum_{xi
  in S} exp(beta_D R(xi))``. A demonstration far outside the range of ``S`` then
  makes the term grow without bound along the direction in which it beats ``S``
  by most, which pulls the belief there whatever the person wants.
- ``"paper"``, the unnormalized term of eq. (DP6) of the DemPref paper,
  ``exp(beta_D w . sum_D Phi(xi_D))``. It peaks at ``w`` parallel to the summed
  demonstration features whatever ``beta_D`` is, so ``beta_D`` only sets how
  sharply; its useful values depend on the feature scale.

The choice model's ``delta`` and/or ``beta``, and the demonstrations' ``beta_D``,
can be sampled jointly with ``w`` (paper appendix; ``learn``).

Belief samples always have the axis order ``(n_samples, d)``.

The sampler advances ``n_chains`` random-walk Metropolis–Hastings chains
together in NumPy; each step costs one vectorized evaluation of the log
posterior for all chains and all answers. During burn-in the proposal scale
adapts towards an acceptance rate of 0.3 (and is frozen afterwards, so the
kept draws come from a valid, non-adaptive chain).

Prior of the learned human-model parameters: ``delta`` uniform on
``[0, delta_max]``, ``beta`` uniform on ``[0, beta_max]`` and ``beta_D`` uniform
on ``[0, beta_demo_max]`` — nothing is assumed beyond non-negativity and a
generous bound that keeps the posterior proper (with only "About Equal" answers
the likelihood grows without bound in ``delta``). A learned ``beta_D`` is part
of the sampled state only while the belief has demonstrations.

Every formula of the belief and of the sampler's steps is written out in
``docs/model.md``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from dempref.core.choice import (
    BETA_PRIOR_MAX,
    DELTA_PRIOR_MAX,
    ChoiceModel,
    answered_log_likelihood,
    check_answers,
)
from dempref.errors import InputError
from dempref.util._checks import as_float_array, check_choice, check_nonnegative, check_positive_int
from dempref.util.diagnostics import Diagnostic, effective_sample_size
from dempref.util.seeding import RngLike, as_generator, unit_ball

LEARNABLE = ("delta", "beta", "beta_demo")
"""Human-model parameters that can be sampled jointly with ``w``: the choice model's
``delta`` and ``beta`` (of the answers) and the demonstrations' ``beta_D``."""

DELTA_MAX = DELTA_PRIOR_MAX
"""Default upper end of the uniform prior of a learned ``delta`` (declared by the weak model)."""

BETA_MAX = BETA_PRIOR_MAX
"""Default upper end of the uniform prior of a learned ``beta`` (declared by the models)."""

BETA_DEMO_MAX = BETA_MAX
"""Default upper end of the uniform prior of a learned ``beta_D``: the bound of a learned
``beta``, so that a demonstration is never assumed more rational than an answer could be."""

DEMO_LIKELIHOODS = ("inclusive", "normalized", "paper")
"""The demonstration likelihoods, by name; the first is the default."""

NORMALIZED_LIKELIHOODS = ("inclusive", "normalized")
"""The likelihoods that compare a demonstration with a trajectory set."""

LEARNED = "learned"
"""The ``beta_D`` of a likelihood whose default is to learn it jointly with ``w``."""

DEFAULT_BETA_DEMO: dict[str, float | str] = {"inclusive": LEARNED, "normalized": 5.0, "paper": 1.0}
"""``beta_D`` when none is given, per demonstration likelihood.

Inclusive: learned jointly with ``w`` (how rational a demonstrator is, is not known in
advance: a driven demonstration may be excellent or poor). Normalized: 5, the library's
earlier default (the users' beta of our earlier sweeps). Paper form: 1; with features of order
one, the paper's 0.02 (which belongs to the authors' feature units) makes a
demonstration almost uninformative, and above about 1 the form's peak no longer moves
(see the ``demos`` experiment).
"""


def describe_beta_demo() -> str:
    """The defaults of :data:`DEFAULT_BETA_DEMO` in words, for help texts."""
    return ", ".join(
        f"{'learned' if v == LEARNED else f'{v:g}'} {k}" for k, v in DEFAULT_BETA_DEMO.items()
    )


@dataclass(frozen=True)
class SamplerSettings:
    """Settings of the Metropolis–Hastings sampler.

    Attributes:
        n_samples: kept samples ``M``.
        burn_in: steps discarded at the start of every chain.
        thin: steps between kept draws of a chain.
        n_chains: chains run side by side (``n_samples`` must be a multiple).
        proposal_scale: initial standard deviation of the Gaussian random
            walk on ``w`` (learned parameters move by this times their prior width).
        adapt: adapt the proposal scale during burn-in.
    """

    n_samples: int = 100
    burn_in: int = 300
    thin: int = 10
    n_chains: int = 100
    proposal_scale: float = 0.1
    adapt: bool = True

    def __post_init__(self) -> None:
        check_positive_int("n_samples", self.n_samples)
        check_positive_int("burn_in", self.burn_in, minimum=0)
        check_positive_int("thin", self.thin)
        check_positive_int("n_chains", self.n_chains)
        if self.n_samples % self.n_chains:
            raise InputError(
                f"`n_samples` ({self.n_samples}) must be a multiple of `n_chains` "
                f"({self.n_chains}); e.g. n_chains={largest_divisor(self.n_samples, 20)}."
            )
        if not np.isfinite(self.proposal_scale) or self.proposal_scale <= 0:
            raise InputError(f"`proposal_scale` must be > 0; got {self.proposal_scale!r}.")


def largest_divisor(n: int, at_most: int) -> int:
    """The largest divisor of ``n`` that is at most ``at_most`` (a number of chains)."""
    return max(k for k in range(1, min(n, at_most) + 1) if n % k == 0)


@dataclass(frozen=True)
class BeliefSamples:
    """Samples of the belief, with the sampler's diagnostics.

    Attributes:
        weights: ``(n_samples, d)`` reward weights.
        delta: ``(n_samples,)`` when delta is learned, else ``None``.
        beta: ``(n_samples,)`` when beta is learned, else ``None``.
        beta_demo: ``(n_samples,)`` when ``beta_D`` is learned (and there are
            demonstrations), else ``None``.
        acceptance_rate: fraction of accepted proposals after burn-in.
        ess: effective-sample-size estimate of the kept samples: the ESS of
            the post-burn-in trace they are thinned from (minimum over
            coordinates), capped at their number.
        diagnostics: warnings about the run, with the fix.
    """

    weights: np.ndarray
    delta: np.ndarray | None = None
    beta: np.ndarray | None = None
    beta_demo: np.ndarray | None = None
    acceptance_rate: float = float("nan")
    ess: float = float("nan")
    diagnostics: tuple[Diagnostic, ...] = ()

    @property
    def n_samples(self) -> int:
        """Number of samples ``M``."""
        return len(self.weights)

    def choice_params(self) -> dict[str, np.ndarray]:
        """Per-sample overrides for :meth:`ChoiceModel.log_probs` (learned parameters of the
        answers only; a learned ``beta_D`` is not the answers')."""
        params = {}
        if self.delta is not None:
            params["delta"] = self.delta
        if self.beta is not None:
            params["beta"] = self.beta
        return params

    def mean_direction(self) -> np.ndarray:
        """Unit-norm mean of the weight samples (the point estimate), ``(d,)``."""
        mean = self.weights.mean(axis=0)
        norm = np.linalg.norm(mean)
        return mean / norm if norm > 0 else mean


@dataclass(frozen=True, eq=False)
class Belief:
    """Everything the posterior over ``w`` is conditioned on. Immutable:
    :meth:`with_demonstrations` and :meth:`with_answer` return new beliefs.

    Attributes:
        d: feature dimension.
        choice: the human choice model of the answers.
        beta_demo: rationality of the demonstrations ``beta_D``; ``None``:
            :data:`DEFAULT_BETA_DEMO` of the likelihood: a number, or for the inclusive
            likelihood learned (``"beta_demo"`` joins ``learn`` and this stays ``None``).
            ``None`` whenever ``beta_D`` is learned.
        demonstrations: ``(L, d)`` features of the demonstrations.
        demo_normalizer: ``(N, d)`` trajectory set a demonstration is compared with
            (needed by ``"inclusive"`` and ``"normalized"``).
        demo_likelihood: ``"inclusive"``, ``"normalized"`` or ``"paper"``; ``None``:
            inclusive when ``demo_normalizer`` is given, else the paper's form.
        queries: ``(n_answers, K, d)`` features of the answered queries.
        answers: ``(n_answers,)`` the answers.
        learn: names of human-model parameters sampled with ``w``, a subset of
            :data:`LEARNABLE` (``"delta"``, ``"beta"``, ``"beta_demo"``).
        delta_max, beta_max, beta_demo_max: upper ends of their uniform priors;
            ``None`` (``delta_max``, ``beta_max``): the bound the choice model declares
            in its ``learnable``.
    """

    d: int
    choice: ChoiceModel
    beta_demo: float | None = None
    demonstrations: np.ndarray = field(default=None)  # type: ignore[assignment]
    demo_normalizer: np.ndarray | None = None
    demo_likelihood: str = None  # type: ignore[assignment]
    queries: np.ndarray = field(default=None)  # type: ignore[assignment]
    answers: np.ndarray = field(default=None)  # type: ignore[assignment]
    learn: tuple[str, ...] = ()
    delta_max: float | None = None
    beta_max: float | None = None
    beta_demo_max: float = BETA_DEMO_MAX

    def __post_init__(self) -> None:
        check_positive_int("d", self.d)
        likelihood = self.demo_likelihood
        if likelihood is None:
            likelihood = DEMO_LIKELIHOODS[0] if self.demo_normalizer is not None else "paper"
        check_choice("demo_likelihood", likelihood, DEMO_LIKELIHOODS)
        if likelihood == "paper" and self.demo_normalizer is not None:
            raise InputError(
                "`demo_normalizer` is given but demo_likelihood='paper' does not normalize; "
                "drop one of them."
            )
        object.__setattr__(self, "demo_likelihood", likelihood)
        object.__setattr__(self, "learn", tuple(self.learn))
        if self.beta_demo is None and "beta_demo" not in self.learn:
            default = DEFAULT_BETA_DEMO[likelihood]
            if default == LEARNED:
                object.__setattr__(self, "learn", (*self.learn, "beta_demo"))
            else:
                object.__setattr__(self, "beta_demo", default)
        if self.beta_demo is not None:
            if "beta_demo" in self.learn:
                raise InputError(
                    f"`beta_demo` is {self.beta_demo!r} but `learn` names 'beta_demo' (learned "
                    "jointly with w); give one of them."
                )
            value = float(check_nonnegative("beta_demo", self.beta_demo))
            object.__setattr__(self, "beta_demo", value)
        for name in self.learn:
            if name not in LEARNABLE:
                raise InputError(f"`learn` may name {LEARNABLE}; got {name!r}.")
            if name == "beta_demo":
                if likelihood == "paper":
                    raise InputError(
                        "beta_demo cannot be learned with demo_likelihood='paper': its term "
                        "exp(beta_D w . Phi_D) grows without bound in beta_D wherever "
                        "w . Phi_D > 0, so a learned beta_D would sit at its prior's upper "
                        "end; use demo_likelihood='inclusive' or fix beta_demo."
                    )
                continue
            if name not in getattr(self.choice, "learnable", LEARNABLE):
                raise InputError(
                    f"{name} cannot be learned with {self.choice.name} queries: only "
                    f"{', '.join(self.choice.learnable)} can (delta needs weak queries, "
                    "with About Equal)."
                )
        if len(set(self.learn)) != len(self.learn):
            raise InputError(f"`learn` names a parameter twice: {self.learn!r}.")
        for name in ("delta_max", "beta_max", "beta_demo_max"):
            value = getattr(self, name)
            if value is None and name != "beta_demo_max":
                continue
            if not np.isfinite(value) or value <= 0:
                raise InputError(f"`{name}` must be a finite number > 0; got {value!r}.")
        if self.demonstrations is None:
            object.__setattr__(self, "demonstrations", np.zeros((0, self.d)))
        if self.queries is None:
            object.__setattr__(self, "queries", np.zeros((0, 2, self.d)))
            object.__setattr__(self, "answers", np.zeros(0, dtype=np.int64))
        if (
            likelihood in NORMALIZED_LIKELIHOODS
            and self.demo_normalizer is None
            and len(self.demonstrations)
        ):
            raise _missing_normalizer(self.d)
        if self.demo_normalizer is not None:
            normalizer = as_float_array(
                "demo_normalizer", self.demo_normalizer, ndim=2, shape_hint=f"(N, {self.d})"
            )
            _check_d("demo_normalizer", normalizer, self.d)
            object.__setattr__(self, "demo_normalizer", normalizer)

    # ----- conditioning ----------------------------------------------------------------
    @property
    def n_answers(self) -> int:
        """Number of answered queries."""
        return len(self.answers)

    def with_demonstrations(self, features: Any) -> Belief:
        """A belief that also knows demonstrations with ``features`` ``(L, d)`` or ``(d,)``."""
        array = np.atleast_2d(
            as_float_array("demonstrations", features, ndim=(1, 2), shape_hint=f"(L, {self.d})")
        )
        _check_d("demonstrations", array, self.d)
        if self.demo_likelihood in NORMALIZED_LIKELIHOODS and self.demo_normalizer is None:
            raise _missing_normalizer(self.d)
        return replace(self, demonstrations=np.concatenate([self.demonstrations, array]))

    def with_answer(self, query: Any, answer: Any) -> Belief:
        """A belief that also knows ``answer`` to ``query`` (features ``(K, d)``)."""
        features = as_float_array("query", query, ndim=2, shape_hint=f"(K, {self.d})")
        _check_d("query", features, self.d)
        self.choice.check_options(len(features))
        if self.n_answers and features.shape[0] != self.queries.shape[1]:
            raise InputError(
                f"every query of a belief has the same number of options; this one has "
                f"{features.shape[0]}, earlier ones {self.queries.shape[1]}."
            )
        checked = check_answers(self.choice, [answer], len(features))
        queries = (
            features[None] if not self.n_answers else np.concatenate([self.queries, features[None]])
        )
        return replace(self, queries=queries, answers=np.concatenate([self.answers, checked]))

    # ----- the log posterior -------------------------------------------------------------
    @property
    def learned(self) -> tuple[str, ...]:
        """The learned parameters in the sampled state, in order: those of ``learn``,
        except ``beta_demo`` while there is no demonstration (nothing to learn it from)."""
        if len(self.demonstrations):
            return self.learn
        return tuple(name for name in self.learn if name != "beta_demo")

    @property
    def n_dim(self) -> int:
        """Dimension of the sampled state: ``d`` plus learned parameters."""
        return self.d + len(self.learned)

    def prior_upper(self, name: str) -> float:
        """The upper end of the uniform prior of learned parameter ``name``: the belief's
        own bound where it sets one, else the one the choice model declares."""
        if name == "beta_demo":
            return self.beta_demo_max
        given = {"delta": self.delta_max, "beta": self.beta_max}.get(name)
        return float(self.choice.learnable[name]) if given is None else given

    def _split(self, state: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        weights = state[:, : self.d]
        params = {name: state[:, self.d + i] for i, name in enumerate(self.learned)}
        return weights, params

    def log_posterior(self, state: np.ndarray) -> np.ndarray:
        """Unnormalized log posterior of states ``(C, d + n_learned)`` -> ``(C,)``.

        ``-inf`` outside the support (``||w|| > 1`` or a learned parameter
        outside its prior range).
        """
        weights, params = self._split(state)
        inside = np.einsum("cd,cd->c", weights, weights) <= 1.0
        for name, values in params.items():
            inside &= (values >= 0) & (values <= self.prior_upper(name))
        out = np.full(len(state), -np.inf)
        if not inside.any():
            return out
        chain_params = {name: values[inside] for name, values in params.items()}
        out[inside] = self.log_likelihood(weights[inside], chain_params)
        return out

    def log_likelihood(
        self, weights: np.ndarray, params: dict[str, np.ndarray] | None = None
    ) -> np.ndarray:
        """Log likelihood of the demonstrations and answers, weights ``(C, d)`` -> ``(C,)``.

        ``params``: per-chain values ``(C,)`` of the learned human-model parameters
        (``beta_demo`` enters the demonstrations' term, the others the answers').
        No prior term: :meth:`log_posterior` adds the support of the prior.
        """
        answer_params = dict(params or {})
        beta_demo = answer_params.pop("beta_demo", None)
        total = self.log_demo_likelihood(weights, beta_demo)
        if self.n_answers:
            total = total + answered_log_likelihood(
                self.choice,
                weights,
                self.queries,
                self.answers,
                differences=self._differences,
                **answer_params,
            )
        return total

    def log_demo_likelihood(
        self, weights: np.ndarray, beta_demo: np.ndarray | None = None
    ) -> np.ndarray:
        """``log P(D | w)`` of the demonstrations for weights ``(C, d)`` -> ``(C,)``.

        ``beta_demo``: per-chain ``beta_D`` ``(C,)`` (a learned one); default the belief's.
        """
        if beta_demo is None and "beta_demo" in self.learned:
            raise InputError("this belief learns beta_demo: pass each chain's beta_demo.")
        if not len(self.demonstrations) or (beta_demo is None and self.beta_demo == 0):
            return np.zeros(len(weights))
        beta = np.full(len(weights), self.beta_demo) if beta_demo is None else beta_demo
        # (C, L) scaled rewards of each demonstration.
        demo_rewards = beta[:, None] * (weights @ self.demonstrations.T)
        if self.demo_normalizer is None:
            return demo_rewards.sum(axis=1)
        log_z = self._log_partition(weights, beta)
        if self.demo_likelihood == "normalized":
            return demo_rewards.sum(axis=1) - len(self.demonstrations) * log_z
        # Inclusive: each demonstration is one choice among S and itself.
        return (demo_rewards - np.logaddexp(log_z[:, None], demo_rewards)).sum(axis=1)

    def _log_partition(self, weights: np.ndarray, beta: np.ndarray) -> np.ndarray:
        """``log sum_{xi in S} exp(beta_D w . Phi(xi))`` for weights ``(C, d)`` and per-chain
        ``beta_D`` ``(C,)`` -> ``(C,)``.

        The sampler evaluates this for every chain at every step, over thousands of
        trajectories, so it runs in float32 after subtracting each row's maximum: the
        terms lie in ``(0, 1]`` and the result is exact to about 1e-6 relative (far below
        what moves an acceptance decision), with no overflow for any ``beta_D R``.
        """
        normalizer = self._normalizer32
        logits = (beta[:, None] * weights).astype(np.float32) @ normalizer.T
        top = logits.max(axis=1, keepdims=True)
        np.subtract(logits, top, out=logits)
        np.exp(logits, out=logits)
        return top[:, 0].astype(np.float64) + np.log(logits.sum(axis=1, dtype=np.float64))

    @functools.cached_property
    def _differences(self) -> np.ndarray | None:
        """``(d, n)`` option differences of two-option answered queries, kept for the sampler."""
        if self.queries.shape[1] != 2:
            return None
        return np.ascontiguousarray((self.queries[:, 1, :] - self.queries[:, 0, :]).T)

    @functools.cached_property
    def _normalizer32(self) -> np.ndarray:
        return np.ascontiguousarray(self.demo_normalizer, dtype=np.float32)

    # ----- sampling -------------------------------------------------------------------
    def sample(
        self,
        settings: SamplerSettings | None = None,
        *,
        rng: RngLike = None,
        init: BeliefSamples | np.ndarray | None = None,
    ) -> BeliefSamples:
        """Draw samples of the belief by Metropolis–Hastings.

        Args:
            settings: sampler settings (defaults: 100 samples, 100 chains,
                burn-in 300, thinning 10).
            rng: Generator or seed.
            init: starting states, e.g. the previous belief's samples (a warm
                start); default draws from the prior (uniform on the ball, and
                the learned parameters uniform on their ranges).

        Returns:
            :class:`BeliefSamples` with ``n_samples`` samples and diagnostics.
        """
        settings = settings or SamplerSettings()
        generator = as_generator(rng)
        n_chains = settings.n_chains
        state = self._initial_states(n_chains, init, generator)
        log_p = self.log_posterior(state)
        scale = np.full(self.n_dim, settings.proposal_scale)
        for i, name in enumerate(self.learned):
            scale[self.d + i] *= self.prior_upper(name) / 2
        per_chain = settings.n_samples // n_chains
        n_steps = settings.burn_in + settings.thin * per_chain
        # Random numbers for all steps at once: one call instead of two per step.
        noise = generator.standard_normal((n_steps, n_chains, self.n_dim))
        log_u = np.log(generator.random((n_steps, n_chains)))
        trace = np.empty((n_chains, n_steps - settings.burn_in, self.n_dim))
        accepted_after_burn = 0
        window_accepts = 0
        for step in range(n_steps):
            proposal = state + noise[step] * scale
            log_p_new = self.log_posterior(proposal)
            accept = log_u[step] < log_p_new - log_p
            state = np.where(accept[:, None], proposal, state)
            log_p = np.where(accept, log_p_new, log_p)
            if step < settings.burn_in:
                window_accepts += int(accept.sum())
                if settings.adapt and (step + 1) % 25 == 0:
                    rate = window_accepts / (25 * n_chains)
                    scale *= np.exp(np.clip(2.0 * (rate - 0.3), -1.0, 1.0))
                    window_accepts = 0
            else:
                accepted_after_burn += int(accept.sum())
                trace[:, step - settings.burn_in] = state
        n_after = (n_steps - settings.burn_in) * n_chains
        acceptance = accepted_after_burn / n_after
        kept = trace[:, settings.thin - 1 :: settings.thin]
        # Thinning keeps a subset of the trace: its ESS is at most the trace's and the count.
        ess = min(effective_sample_size(trace), float(settings.n_samples))
        flat = kept.reshape(-1, self.n_dim)
        weights, params = self._split(flat)
        diagnostics = _sampler_diagnostics(acceptance, ess, settings)
        return BeliefSamples(
            weights=weights.copy(),
            delta=params.get("delta"),
            beta=params.get("beta"),
            beta_demo=params.get("beta_demo"),
            acceptance_rate=float(acceptance),
            ess=float(ess),
            diagnostics=diagnostics,
        )

    def _initial_states(
        self, n_chains: int, init: BeliefSamples | np.ndarray | None, rng: np.random.Generator
    ) -> np.ndarray:
        if init is None:
            state = np.empty((n_chains, self.n_dim))
            state[:, : self.d] = unit_ball(n_chains, self.d, rng=rng)
            for i, name in enumerate(self.learned):
                state[:, self.d + i] = rng.uniform(0, self.prior_upper(name), n_chains)
            return state
        if isinstance(init, BeliefSamples):
            columns = [init.weights] + [
                getattr(init, name)[:, None]
                if getattr(init, name) is not None
                else rng.uniform(0, self.prior_upper(name), (init.n_samples, 1))
                for name in self.learned
            ]
            init = np.concatenate(columns, axis=1)
        array = as_float_array("init", init, ndim=2, shape_hint=f"(n, {self.n_dim})")
        if array.shape[1] != self.n_dim:
            raise InputError(f"`init` must have {self.n_dim} columns; got {array.shape[1]}.")
        pick = rng.choice(len(array), size=n_chains, replace=len(array) < n_chains)
        state = array[pick].copy()
        outside = ~np.isfinite(self.log_posterior(state))
        if outside.any():
            state[outside] = self._initial_states(int(outside.sum()), None, rng)
        return state


def _missing_normalizer(d: int) -> InputError:
    return InputError(
        "the inclusive and normalized demonstration likelihoods need `demo_normalizer`, a "
        f"trajectory set of shape (N, {d}) to compare a demonstration with (e.g. the query "
        "set's trajectories); or choose demo_likelihood='paper'."
    )


def _check_d(name: str, array: np.ndarray, d: int) -> None:
    if array.shape[-1] != d:
        raise InputError(f"`{name}` must have d = {d} features per row; got {array.shape[-1]}.")


def _sampler_diagnostics(
    acceptance: float, ess: float, settings: SamplerSettings
) -> tuple[Diagnostic, ...]:
    found = []
    if acceptance < 0.1:
        found.append(
            Diagnostic(
                "acceptance",
                "warning",
                f"acceptance rate {acceptance:.2f} is below 0.1; lower "
                "`proposal_scale` or lengthen `burn_in` so it can adapt",
            )
        )
    elif acceptance > 0.9:
        found.append(
            Diagnostic(
                "acceptance",
                "warning",
                f"acceptance rate {acceptance:.2f} is above 0.9; raise `proposal_scale`",
            )
        )
    if np.isfinite(ess) and ess < settings.n_samples / 4:
        found.append(
            Diagnostic(
                "ess",
                "warning",
                f"effective sample size {ess:.0f} is below a quarter of the "
                f"{settings.n_samples} samples; raise `thin` or `burn_in`",
            )
        )
    return tuple(found)
