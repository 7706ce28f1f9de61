"""Benchmarks of the core engine against plain NumPy references (``dempref bench``).

Each figure is the best of a few repetitions of one operation, measured in
the same run as the references, so the ratios hold on whatever machine runs
it:

* query selection over 500,000 random queries (``d = 4``, ``M = 100``) by
  information gain and volume removal, strict and weak (the fused kernels of
  :mod:`dempref.core.kernels`), and by the other acquisitions (a ranking of
  ``K = 3``, the best of 4, disagreement, regret, Thompson sampling), each
  against dempref's NumPy path (``kernel="numpy"``, timed alternately with the
  kernel so both see the same load) and against a plain float64 evaluation of
  the formula (:mod:`dempref.bench.naive`);
* one belief update after 25 answers (burn-in and thinning included), against
  a single-chain Metropolis–Hastings with the authors' settings (burn-in 1000,
  thinning 50, one step per Python iteration);
* optionally, the peak memory of a selection over 5,000,000 candidates,
  measured in a fresh process.

Every row carries the 1-minute load average when it was measured: on a shared
machine absolute figures move with it, the ratios much less.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dempref.bench import naive
from dempref.core.acquisition import get_acquisition
from dempref.core.belief import Belief, BeliefSamples, SamplerSettings
from dempref.core.choice import ChoiceModel, Ranking, Strict, Weak
from dempref.core.objective import Objective
from dempref.core.search import select_query
from dempref.queries.sets import QuerySet


@dataclass(frozen=True)
class SelectionCase:
    """One benchmarked selection: a choice model, an acquisition, options per query."""

    label: str
    choice: ChoiceModel
    acquisition: str
    n_options: int = 2
    max_queries: int | None = None
    """Fewer queries for a case whose naive reference is slow (the whole row uses them)."""


SELECTION_CASES = (
    SelectionCase("information strict", Strict(), "information"),
    SelectionCase("information weak", Weak(), "information"),
    SelectionCase("volume strict", Strict(), "volume"),
    SelectionCase("volume weak", Weak(), "volume"),
    SelectionCase("information ranking K=3", Ranking(), "information", 3, 100_000),
    SelectionCase("information best of 4", Strict(), "information", 4),
    SelectionCase("disagreement weak", Weak(), "disagreement", max_queries=50_000),
    SelectionCase("regret", Strict(), "regret"),
    SelectionCase("thompson", Strict(), "thompson"),
)
"""The selections of the table, in its order."""


def load_average() -> float:
    """The 1-minute load average (``nan`` where the system does not say)."""
    try:
        return os.getloadavg()[0]
    except OSError:
        return float("nan")


def _best_time(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    best, result = float("inf"), None
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    return best, result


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


def _alternating_best(fns: dict[str, Callable[[], Any]], repeat: int) -> dict[str, tuple]:
    """Best time and last result of each function, the functions taking turns."""
    best = {name: (float("inf"), None) for name in fns}
    for _ in range(repeat):
        for name, fn in fns.items():
            start = time.perf_counter()
            result = fn()
            elapsed = time.perf_counter() - start
            best[name] = (min(best[name][0], elapsed), result)
    return best


def bench_selection(
    n_queries: int = 500_000,
    d: int = 4,
    n_samples: int = 100,
    *,
    repeat: int = 3,
    seed: int = 0,
    reference: bool = True,
    cases: tuple[SelectionCase, ...] = SELECTION_CASES,
    on_step: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Time one selection of every case: dempref, its NumPy path, and the naive reference.

    ``on_step(operation)`` is called as each case starts (a progress bar's hook).

    Returns:
        One row per case: ``operation``, ``n_queries``, ``seconds`` (dempref),
        ``kernel`` (whether a fused kernel scanned), ``numpy_seconds`` and
        ``numpy_speedup`` (its NumPy path, for cases with a kernel),
        ``reference_seconds``, ``speedup`` and ``same_choice`` (the naive
        reference), ``load`` (the load average before the row).

    Raises:
        InputError: with ``reference``, a case whose choice model or acquisition the naive
            reference has no formula for (:func:`dempref.bench.naive.check_reference`).
    """
    if reference:  # before anything is timed: a case with no reference is refused
        for case in cases:
            naive.check_reference(case.choice, case.acquisition)
    rng = np.random.default_rng(seed)
    weights = rng.standard_normal((n_samples, d))
    weights /= np.maximum(1.0, np.linalg.norm(weights, axis=1, keepdims=True))
    samples = BeliefSamples(weights)
    sets: dict[int, QuerySet] = {}
    rows = []
    for case in cases:
        if case.n_options not in sets:
            sets[case.n_options] = rng.standard_normal((n_queries, case.n_options, d))
        n = min(n_queries, case.max_queries or n_queries)
        if on_step is not None:
            on_step(f"select {case.label}")
        query_set = QuerySet.from_queries(sets[case.n_options][:n])
        acquisition = get_acquisition(case.acquisition)
        has_kernel = (
            Objective(samples, case.choice, acquisition).fused_scorer(query_set) is not None
        )
        row: dict[str, Any] = {
            "operation": f"select {case.label}",
            "n_queries": n,
            "kernel": has_kernel,
            "load": load_average(),
        }
        fns = {
            "dempref": lambda q=query_set, c=case.choice, a=acquisition: select_query(
                q, Objective(samples, c, a, rng=seed)
            )
        }
        if has_kernel:
            fns["numpy"] = lambda q=query_set, c=case.choice, a=acquisition: select_query(
                q, Objective(samples, c, a, rng=seed), kernel="numpy"
            )
        fns["dempref"]()  # the first call may compile (or load) the kernel
        timed = _alternating_best(fns, repeat)
        seconds, selection = timed["dempref"]
        row["seconds"] = seconds
        if has_kernel:
            row["numpy_seconds"] = timed["numpy"][0]
            row["numpy_speedup"] = timed["numpy"][0] / seconds
            row["numpy_same_choice"] = bool(timed["numpy"][1].index == selection.index)
        if reference:
            context = acquisition.context(samples, np.random.default_rng(seed))
            ref_seconds, ref_index = _best_time(
                lambda q=query_set, c=case, x=context: naive.best_query(
                    q.features, weights, c.choice, c.acquisition, x
                ),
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
    n_answers: int = 25,
    d: int = 4,
    *,
    repeat: int = 5,
    seed: int = 0,
    reference: bool = True,
    on_step: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Time one belief update after ``n_answers`` weak answers (``on_step(operation)`` is
    called as it starts)."""
    if on_step is not None:
        on_step("belief update")
    rng = np.random.default_rng(seed)
    belief = Belief(d, Weak())
    w_true = rng.standard_normal(d)
    for _ in range(n_answers):
        query = rng.standard_normal((2, d))
        belief = belief.with_answer(query, int(np.argmax(query @ w_true)))
    settings = SamplerSettings()
    previous = belief.sample(settings, rng=1)
    load = load_average()
    seconds, samples = _best_time(lambda: belief.sample(settings, rng=2, init=previous), repeat)
    row = {
        "operation": f"belief update ({n_answers} answers, M={settings.n_samples}, "
        f"{settings.n_chains} chains, burn-in {settings.burn_in}, "
        f"thin {settings.thin})",
        "seconds": seconds,
        "load": load,
        "acceptance_rate": samples.acceptance_rate,
        "ess": samples.ess,
    }
    if reference:
        ref_seconds, _ = _best_time(lambda: reference_update(belief, settings.n_samples, rng), 1)
        row.update(reference_seconds=ref_seconds, speedup=ref_seconds / seconds)
    return row


def peak_memory(n_queries: int = 5_000_000) -> dict[str, float]:
    """Peak memory of a fresh process that selects one of ``n_queries`` random queries.

    The process builds ``n_queries`` two-option queries (``d = 4``, float64),
    warms the kernels up on a small set, then selects by weak information gain.

    Returns:
        MiB: ``peak_mib`` (peak resident set, ``VmHWM``), ``before_mib`` (resident
        just before the selection: interpreter, libraries, the query set),
        ``queries_mib`` (the query array), ``libraries_file_mib`` (file-backed
        resident pages, mostly shared libraries such as LLVM's).
    """
    code = (
        "import json\nfrom dempref.bench.compare import _memory_probe\n"
        f"print(json.dumps(_memory_probe({n_queries})))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _memory_probe(n_queries: int) -> dict[str, float]:
    rng = np.random.default_rng(0)
    samples = BeliefSamples(rng.standard_normal((100, 4)) / 2)
    information = get_acquisition("information")
    warm = QuerySet.from_queries(rng.standard_normal((1000, 2, 4)))
    select_query(warm, Objective(samples, Weak(), information))  # loads the kernels
    query_set = QuerySet.from_queries(rng.standard_normal((n_queries, 2, 4)))
    # Building the set passes through a temporary copy; the peak of interest starts here.
    peak_reset = _reset_peak()
    before = _status_mib("VmRSS")
    select_query(query_set, Objective(samples, Weak(), information))
    return {
        "peak_mib": current_peak_mib(),
        "peak_reset": peak_reset,
        "before_mib": before,
        "queries_mib": query_set.features.nbytes / 2**20,
        "libraries_file_mib": _status_mib("RssFile"),
    }


def _reset_peak() -> bool:
    """Start ``VmHWM`` anew at the current resident set (Linux ``clear_refs``)."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        return False
    return True


def _status_mib(key: str) -> float:
    """A field of ``/proc/self/status`` in MiB (``nan`` where there is none)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def current_peak_mib() -> float:
    """Peak resident memory of this process's address space so far, MiB.

    Read from ``VmHWM`` (Linux), which starts anew at ``exec``; ``ru_maxrss``
    would include the parent's peak inherited through ``fork``.
    """
    peak = _status_mib("VmHWM")
    return peak if np.isfinite(peak) else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
