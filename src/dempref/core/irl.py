r"""Bayesian inverse reinforcement learning (Ramachandran & Amir 2007), the baseline.

A belief over ``w`` from demonstrations alone, with the Boltzmann-rational
demonstrator normalized over the domain's trajectory space:

.. math::
    P(w \mid D) \propto P(w) \prod_{\xi^D \in D}
        \frac{\exp(\beta\, w \cdot \Phi(\xi^D))}{\int \exp(\beta\, w \cdot \Phi(\xi))\, d\xi}

The integral over all trajectories is estimated with a sample of ``N``
trajectories of the domain (e.g. the trajectories of its query set): the
normalizer is :math:`\sum_{i} \exp(\beta w \cdot \Phi(\xi_i))`, up to the
constant ``N`` that does not depend on ``w``. Unlike the paper's DemPref
prior (the unnormalized form), the normalizer makes the likelihood of a
demonstration depend on how good it is *relative to the alternatives*, which
is what BIRL's Boltzmann policy model means. ``P(w)`` is uniform on the unit
ball, as everywhere in dempref, and the posterior is sampled by the
Metropolis–Hastings sampler of :class:`dempref.core.belief.Belief`.

References:
    Ramachandran, Amir, *Bayesian Inverse Reinforcement Learning*, IJCAI 2007.
    Bıyık et al., *Learning Reward Functions from Diverse Sources of Human
    Feedback*, IJRR 2022 (the IRL baseline of hypotheses H3, H4).
"""

from __future__ import annotations

from typing import Any

from dempref.core.belief import Belief, BeliefSamples, SamplerSettings
from dempref.core.choice import Strict
from dempref.errors import InputError
from dempref.util._checks import as_float_array, check_nonnegative
from dempref.util.seeding import RngLike


def irl_belief(demonstrations: Any, trajectory_sample: Any, *, beta: float = 1.0) -> Belief:
    """The BIRL posterior as a :class:`~dempref.core.belief.Belief` (to sample, or to add
    queries to).

    Args:
        demonstrations: ``(L, d)`` features of the demonstrations (or ``(d,)``).
        trajectory_sample: ``(N, d)`` features of trajectories of the domain
            over which the demonstration likelihood is normalized.
        beta: rationality of the demonstrator, ``>= 0``.
    """
    check_nonnegative("beta", beta)
    normalizer = as_float_array("trajectory_sample", trajectory_sample, ndim=2, shape_hint="(N, d)")
    d = normalizer.shape[1]
    demos = as_float_array("demonstrations", demonstrations, ndim=(1, 2), shape_hint=f"(L, {d})")
    demos = demos.reshape(-1, demos.shape[-1])
    if demos.shape[1] != d:
        raise InputError(
            f"`demonstrations` have d = {demos.shape[1]} features but `trajectory_sample` "
            f"has d = {d}."
        )
    belief = Belief(d, Strict(), beta_demo=beta, demo_normalizer=normalizer)
    return belief.with_demonstrations(demos)


def bayesian_irl(
    demonstrations: Any,
    trajectory_sample: Any,
    *,
    beta: float = 1.0,
    settings: SamplerSettings | None = None,
    rng: RngLike = None,
) -> BeliefSamples:
    """Samples of the Bayesian-IRL posterior over ``w`` from demonstrations alone.

    Args:
        demonstrations: ``(L, d)`` demonstration features.
        trajectory_sample: ``(N, d)`` trajectory features estimating the normalizer.
        beta: rationality of the demonstrator.
        settings: Metropolis–Hastings settings.
        rng: Generator or seed.

    Returns:
        :class:`~dempref.core.belief.BeliefSamples` with the sampler's diagnostics.
    """
    belief = irl_belief(demonstrations, trajectory_sample, beta=beta)
    return belief.sample(settings, rng=rng)
