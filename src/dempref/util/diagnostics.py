"""Sampler diagnostics as data: the CLI and the app only render them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Diagnostic:
    """One finding about a computation.

    Attributes:
        kind: what was checked, e.g. ``"acceptance"`` or ``"ess"``.
        level: ``"info"`` or ``"warning"``.
        message: what was found, the threshold, and the fix.
    """

    kind: str
    level: str
    message: str


def effective_sample_size(draws: np.ndarray) -> float:
    """Effective sample size of multi-chain draws ``(n_chains, n_draws, n_dim)``.

    The multi-chain estimator of Gelman et al. (BDA3, sec. 11.5) with Geyer's
    initial monotone sequence, as in Stan; the minimum over coordinates. With
    one draw per chain, chains are independent by construction and the
    estimate is the number of chains.

    References:
        Gelman et al., *Bayesian Data Analysis*, 3rd ed., 2013, sec. 11.5.
        Geyer, *Practical Markov chain Monte Carlo*, Statistical Science, 1992.
    """
    n_chains, n_draws, _ = draws.shape
    if n_draws < 2:
        return float(n_chains * n_draws)
    centered = draws - draws.mean(axis=1, keepdims=True)
    size = 2 ** int(np.ceil(np.log2(2 * n_draws)))
    spectrum = np.fft.rfft(centered, n=size, axis=1)
    acov = np.fft.irfft(spectrum * np.conj(spectrum), n=size, axis=1)[:, :n_draws] / n_draws
    within = acov[:, 0].mean(axis=0) * n_draws / (n_draws - 1)
    chain_means = draws.mean(axis=1)
    between = chain_means.var(axis=0, ddof=1) * n_draws if n_chains > 1 else 0.0
    var_plus = within * (n_draws - 1) / n_draws + between / n_draws
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = 1.0 - (within - acov.mean(axis=0)) / var_plus  # (n_draws, n_dim)
    rho[0] = 1.0
    ess = []
    for k in range(rho.shape[1]):
        if not np.isfinite(var_plus[k]) or var_plus[k] <= 0:
            continue
        pair_sums = rho[: (n_draws // 2) * 2, k].reshape(-1, 2).sum(axis=1)
        positive = np.cumprod(pair_sums > 0).astype(bool)
        monotone = np.minimum.accumulate(pair_sums[positive]) if positive.any() else pair_sums[:1]
        tau = -1.0 + 2.0 * monotone.sum()
        ess.append(n_chains * n_draws / max(tau, 1.0 / np.log10(n_chains * n_draws + 10)))
    return float(min(ess)) if ess else float(n_chains * n_draws)
