"""Benchmarks of the core engine against plain NumPy references (``dempref bench``).

Each figure is the best of a few repetitions of one operation, measured in
the same run as a plain reference of the same formula, so the ratio holds on
whatever machine runs it:

* query selection over random two-option queries (``d = 4``, ``M = 100``) by
  information gain and by volume removal, against an unchunked float64 NumPy
  evaluation of eqs. (IG2) and (VR2) over the whole set at once;
* one belief update after 25 answers (burn-in and thinning included), against
  a single-chain Metropolis–Hastings with the authors' settings (burn-in 1000,
  thinning 50, one step per Python iteration);
* optionally, the peak memory of a selection over 5,000,000 candidates,
  measured in a fresh process.
"""

from __future__ import annotations

import resource
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from dempref.acquisition import get_acquisition
from dempref.belief import Belief, BeliefSamples, SamplerSettings
from dempref.choice import ChoiceModel, Strict, Weak
from dempref.queries import QuerySet
from dempref.search import select_query


def _best_time(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    best, result = float("inf"), None
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    return best, result


def reference_selection(
    features: np.ndarray, weights: np.ndarray, model: ChoiceModel, acquisition: str
) -> int:
    """Plain NumPy, float64, whole set at once: the formulas exactly as SPEC.md writes them."""
    rewards = model.beta * np.einsum("md,nkd->mnk", weights, features)
    diff = rewards[..., 1] - rewards[..., 0]
    if model.name == "strict":
        p = np.stack([1 / (1 + np.exp(diff)), 1 / (1 + np.exp(-diff))], axis=-1)
    else:
        delta = model.delta
        p0 = 1 / (1 + np.exp(delta + diff))
        p1 = 1 / (1 + np.exp(delta - diff))
        p = np.stack([p0, p1, (np.exp(2 * delta) - 1) * p0 * p1], axis=-1)
    n_samples = len(weights)
    if acquisition == "volume":
        value = 1 - (p.mean(axis=0) ** 2).sum(axis=1)
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = n_samples * p / p.sum(axis=0, keepdims=True)
            value = np.nansum(p * np.log2(ratio), axis=(0, 2)) / n_samples
    return int(np.argmax(value))


def reference_update(belief: Belief, n_samples: int, rng: np.random.Generator) -> np.ndarray:
    """Single-chain random-walk MH from w = 0, sigma 0.1, burn-in 1000, thinning 50."""
    state = np.zeros((1, belief.d))
    log_p = belief.log_posterior(state)
    kept = []
    for step in range(1000 + 50 * n_samples):
        proposal = state + 0.1 * rng.standard_normal(state.shape)
        log_p_new = belief.log_posterior(proposal)
        if np.log(rng.random()) < log_p_new[0] - log_p[0]:
            state, log_p = proposal, log_p_new
        if step >= 1000 and (step - 1000) % 50 == 49:
            kept.append(state[0].copy())
    return np.array(kept)


def bench_selection(
    n_queries: int = 500_000,
    d: int = 4,
    n_samples: int = 100,
    *,
    repeat: int = 3,
    seed: int = 0,
    reference: bool = True,
) -> list[dict[str, Any]]:
    """Time selection by information gain and volume removal, strict and weak."""
    rng = np.random.default_rng(seed)
    query_set = QuerySet.from_queries(rng.standard_normal((n_queries, 2, d)))
    weights = rng.standard_normal((n_samples, d))
    weights /= np.maximum(1.0, np.linalg.norm(weights, axis=1, keepdims=True))
    samples = BeliefSamples(weights)
    rows = []
    for model in (Strict(), Weak()):
        for name in ("information", "volume"):
            acquisition = get_acquisition(name)
            seconds, selection = _best_time(
                lambda m=model, a=acquisition: select_query(query_set, samples, m, a), repeat
            )
            row = {
                "operation": f"select {name} {model.name}",
                "n_queries": n_queries,
                "seconds": seconds,
            }
            if reference:
                ref_seconds, ref_index = _best_time(
                    lambda m=model, n=name: reference_selection(query_set.features, weights, m, n),
                    1,
                )
                row.update(
                    reference_seconds=ref_seconds,
                    speedup=ref_seconds / seconds,
                    same_choice=bool(ref_index == selection.index),
                )
            rows.append(row)
    return rows


def bench_update(
    n_answers: int = 25, d: int = 4, *, repeat: int = 5, seed: int = 0, reference: bool = True
) -> dict[str, Any]:
    """Time one belief update after ``n_answers`` weak answers."""
    rng = np.random.default_rng(seed)
    belief = Belief(d, Weak())
    w_true = rng.standard_normal(d)
    for _ in range(n_answers):
        query = rng.standard_normal((2, d))
        belief = belief.with_answer(query, int(np.argmax(query @ w_true)))
    settings = SamplerSettings()
    previous = belief.sample(settings, rng=1)
    seconds, samples = _best_time(lambda: belief.sample(settings, rng=2, init=previous), repeat)
    row = {
        "operation": f"belief update ({n_answers} answers, M={settings.n_samples}, "
        f"{settings.n_chains} chains, burn-in {settings.burn_in}, "
        f"thin {settings.thin})",
        "seconds": seconds,
        "acceptance_rate": samples.acceptance_rate,
        "ess": samples.ess,
    }
    if reference:
        ref_seconds, _ = _best_time(lambda: reference_update(belief, settings.n_samples, rng), 1)
        row.update(reference_seconds=ref_seconds, speedup=ref_seconds / seconds)
    return row


def peak_memory_mib(n_queries: int = 5_000_000) -> float:
    """Peak resident memory (MiB) of a fresh process that builds a set of ``n_queries``
    random two-option queries (d = 4) and selects one by information gain."""
    code = (
        "from dempref.bench import _memory_probe, current_peak_mib\n"
        f"_memory_probe({n_queries})\n"
        "print(current_peak_mib())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def _memory_probe(n_queries: int) -> None:
    rng = np.random.default_rng(0)
    query_set = QuerySet.from_queries(rng.standard_normal((n_queries, 2, 4)))
    samples = BeliefSamples(rng.standard_normal((100, 4)) / 2)
    select_query(query_set, samples, Weak(), get_acquisition("information"))


def current_peak_mib() -> float:
    """Peak resident memory of this process's address space so far, MiB.

    Read from ``VmHWM`` (Linux), which starts anew at ``exec``; ``ru_maxrss``
    would include the parent's peak inherited through ``fork``.
    """
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
