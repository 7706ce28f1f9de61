import numpy as np
import pytest

from dempref.util.diagnostics import effective_sample_size


def ar1(rho, n_chains, n_draws, seed):
    rng = np.random.default_rng(seed)
    x = np.zeros((n_chains, n_draws, 1))
    x[:, 0, 0] = rng.normal(size=n_chains) / np.sqrt(1 - rho**2)
    for t in range(1, n_draws):
        x[:, t, 0] = rho * x[:, t - 1, 0] + rng.normal(size=n_chains)
    return x


def test_ess_of_independent_draws_is_their_number():
    estimates = [
        effective_sample_size(np.random.default_rng(seed).normal(size=(10, 500, 1)))
        for seed in range(8)
    ]
    assert np.mean(estimates) == pytest.approx(5000, rel=0.08)
    assert min(estimates) > 3500


def test_ess_of_an_ar1_chain_matches_theory():
    rho = 0.8
    ess = effective_sample_size(ar1(rho, 8, 2000, 1))
    assert ess == pytest.approx(16000 * (1 - rho) / (1 + rho), rel=0.25)


def test_ess_sees_chains_that_do_not_mix():
    draws = np.random.default_rng(0).normal(size=(4, 200, 1)) * 0.1
    draws[:, :, 0] += np.array([-5, -1, 1, 5])[:, None]
    assert effective_sample_size(draws) < 50
