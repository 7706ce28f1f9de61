"""How well samplers mix on a GP-reward posterior in D = 200, and what the learner gets.

Usage::

    python benchmarks/gp_sampler.py [--seeds 3] [--answers 0,20,60] [--features 200]

The posterior: a GP reward (``dempref.rewards.gp.GPReward()``, ``D`` random features) on a
synthetic trajectory set (2,000 trajectories, 4 standard-normal features), one
demonstration (the best trajectory of the set under a random GP draw, the
``gp-draw`` truth of the nonlinear experiment) normalized over 1,000 trajectories,
and weak answers (beta 5, delta 1) of that user to random pairs. The reference
posterior is a long run of the learner's sampler (100 chains, 800 steps).

1. **Mixing at stationarity.** 50 chains start from reference draws and run 200
   steps; the figure is the effective sample size (the smallest over the rewards
   of 20 held-out trajectories) per chain per 1,000 likelihood evaluations:

   - ``slice, Gaussian reference``: the learner's sampler
     (:class:`dempref.rewards.gp.GaussianBelief`), elliptical slice sampling around a
     Gaussian with the posterior's curvature at the chains' mean;
   - ``slice, prior reference``: plain elliptical slice sampling (the prior's ellipses);
   - ``random-walk MH``: Gaussian random walk, proposal adapted towards 23 %
     acceptance over 500 steps first.

2. **The learner's protocol.** From the demonstration's posterior, one update per
   answer, each warm-started from the previous samples with the learner's settings
   (``GP_SAMPLER``); the other samplers get the same number of likelihood
   evaluations per update. After the last answer, against the reference, on the
   posterior of the rewards of 500 held-out trajectories: ``mean error``, the RMS
   error of the posterior-mean reward in reference standard deviations (about 0.1
   for 100 independent exact draws), and ``sd ratio``, the mean ratio of posterior
   standard deviations (1 is right).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from dempref.core.belief import SamplerSettings
from dempref.core.choice import Weak
from dempref.experiments.truths import make_truth
from dempref.rewards.gp import GP_SAMPLER, GaussianBelief, GPReward
from dempref.rewards.gp.sampler import elliptical_slice, random_walk_metropolis
from dempref.users import RewardUser
from dempref.util.diagnostics import effective_sample_size

REFERENCE = SamplerSettings(n_samples=4_000, n_chains=100, burn_in=400, thin=10)


def posterior(seed: int, n_answers: int, n_features: int) -> tuple[list[Any], np.ndarray]:
    """The beliefs after the demonstration and after each answer, and held-out ``z``."""
    rng = np.random.default_rng(seed)
    trajectories = rng.standard_normal((2_000, 4))
    held_out = rng.standard_normal((500, 4))
    truth = make_truth("gp-draw", trajectories, rng)
    features = GPReward(n_features=n_features).fit(trajectories)
    choice = Weak(beta=5.0, delta=1.0)
    user = RewardUser(truth, choice, rng=seed)
    belief = GaussianBelief(
        features.n_features, choice, demo_normalizer=features(trajectories[:1000])
    )
    beliefs = [belief.with_demonstrations(features(trajectories[np.argmax(truth(trajectories))]))]
    for _ in range(n_answers):
        query = trajectories[rng.choice(len(trajectories), 2, replace=False)]
        beliefs.append(beliefs[-1].with_answer(features(query), user(query)))
    return beliefs, features(held_out)


def ess_per_1000(draws: np.ndarray, z: np.ndarray, evaluations: float) -> float:
    """ESS per chain per 1,000 evaluations, the smallest over the rewards of ``z``."""
    return effective_sample_size(draws @ z.T) / len(draws) / evaluations * 1000


def mixing(belief: GaussianBelief, start: np.ndarray, z: np.ndarray, seed: int) -> dict:
    steps = 200
    out = {}
    reference = belief.gaussian_approximation(start.mean(axis=0))
    trace = elliptical_slice(
        lambda v: belief.log_posterior(v) - reference.log_density(v),
        start, burn_in=0, n_draws=steps, thin=1, rng=np.random.default_rng(seed),
        reference=reference,
    )  # fmt: skip
    out["slice, Gaussian reference"] = ess_per_1000(trace.draws, z, trace.evaluations * steps)
    trace = elliptical_slice(
        belief.log_likelihood, start, burn_in=0, n_draws=steps, thin=1,
        rng=np.random.default_rng(seed),
    )  # fmt: skip
    out["slice, prior reference"] = ess_per_1000(trace.draws, z, trace.evaluations * steps)
    n_mh = int(round(trace.evaluations * steps))
    trace = random_walk_metropolis(
        belief.log_likelihood, start, burn_in=500, n_draws=n_mh, thin=1,
        rng=np.random.default_rng(seed),
    )  # fmt: skip
    out["random-walk MH"] = ess_per_1000(trace.draws, z, n_mh)
    return out


def judge(samples: np.ndarray, ref: np.ndarray, z: np.ndarray) -> tuple[float, float]:
    rewards, ref_rewards = samples @ z.T, ref @ z.T
    sd = ref_rewards.std(axis=0)
    error = np.sqrt(np.mean(((rewards.mean(0) - ref_rewards.mean(0)) / sd) ** 2))
    return float(error), float(np.mean(rewards.std(axis=0) / sd))


def protocol(beliefs: list[Any], ref: np.ndarray, z: np.ndarray, seed: int) -> dict:
    """Sequential updates with each sampler; (mean error, sd ratio, seconds per update)."""
    settings = GP_SAMPLER
    per_chain = settings.n_samples // settings.n_chains
    steps = settings.burn_in + settings.thin * per_chain
    start = beliefs[0].sample(REFERENCE, rng=seed).weights
    out = {}
    rng = np.random.default_rng(seed + 1)
    samples, evaluations, began = start, [], time.perf_counter()
    for belief in beliefs[1:]:
        drawn = belief.sample(settings, rng=rng, init=samples)
        samples = drawn.weights
        evaluations.append(float(drawn.diagnostics[0].message.split()[0]) * steps)
    seconds = (time.perf_counter() - began) / max(1, len(beliefs) - 1)
    out["slice, Gaussian reference (learner)"] = (*judge(samples, ref, z), seconds)
    budget = int(round(np.mean(evaluations))) if evaluations else steps
    for label in ("slice, prior reference", "random-walk MH"):
        state = start[np.random.default_rng(seed).choice(len(start), settings.n_chains, False)]
        began = time.perf_counter()
        for belief in beliefs[1:]:
            if label.startswith("slice"):
                n_steps = steps
                trace = elliptical_slice(
                    belief.log_likelihood, state, burn_in=settings.burn_in, n_draws=per_chain,
                    thin=settings.thin, rng=rng,
                )  # fmt: skip
            else:
                n_steps = budget
                trace = random_walk_metropolis(
                    belief.log_likelihood, state, burn_in=n_steps // 2, n_draws=per_chain,
                    thin=max(1, (n_steps - n_steps // 2) // per_chain), rng=rng,
                )  # fmt: skip
            state = trace.state
        seconds = (time.perf_counter() - began) / max(1, len(beliefs) - 1)
        kept = trace.draws.reshape(-1, state.shape[1])
        out[f"{label} ({n_steps} steps per update)"] = (*judge(kept, ref, z), seconds)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--answers", default="0,20,60", help="answer counts of part 1")
    parser.add_argument("--protocol-answers", type=int, default=20)
    parser.add_argument("--features", type=int, default=200)
    args = parser.parse_args()
    counts = [int(a) for a in args.answers.split(",")]
    mix: dict[tuple[int, str], list[float]] = {}
    runs: dict[str, list[tuple[float, float, float]]] = {}
    with threadpool_limits(limits=1, user_api="blas"):
        for seed in range(args.seeds):
            beliefs, z = posterior(seed, max(counts + [args.protocol_answers]), args.features)
            for n in counts:
                ref = beliefs[n].sample(REFERENCE, rng=seed).weights
                start = ref[np.random.default_rng(seed).choice(len(ref), 50, replace=False)]
                for label, value in mixing(beliefs[n], start, z[:20], seed).items():
                    mix.setdefault((n, label), []).append(value)
            n = args.protocol_answers
            ref = beliefs[n].sample(REFERENCE, rng=seed + 100).weights
            for label, values in protocol(beliefs[: n + 1], ref, z, seed).items():
                runs.setdefault(label, []).append(values)
    print(f"D = {args.features}; mean over {args.seeds} posteriors (1 demonstration + answers)")
    print()
    print("| answers | sampler | ESS per chain per 1,000 evaluations |")
    print("|---|---|---|")
    for (n, label), values in mix.items():
        print(f"| {n} | {label} | {np.mean(values):.2f} |")
    print()
    print(f"Learner's protocol, {args.protocol_answers} answers:")
    print()
    print("| sampler | mean error (reference sd) | sd ratio | seconds per update |")
    print("|---|---|---|---|")
    for label, values in runs.items():
        error, ratio, seconds = np.mean(values, axis=0)
        print(f"| {label} | {error:.2f} | {ratio:.2f} | {seconds:.3f} |")


if __name__ == "__main__":
    main()
