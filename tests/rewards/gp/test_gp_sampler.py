"""Elliptical slice sampling against the exact Gaussian posterior of a conjugate model, and
the random-walk baseline that does not mix in D = 200."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dempref.rewards.gp.sampler import Gaussian, elliptical_slice
from dempref.util.diagnostics import effective_sample_size


def conjugate(seed, d, n_obs, noise):
    """Prior v ~ N(0, I), observations y = A v + N(0, noise^2): the exact posterior."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n_obs, d)) / np.sqrt(d)
    y = a @ rng.normal(size=d) + noise * rng.normal(size=n_obs)
    precision = np.eye(d) + a.T @ a / noise**2
    cov = np.linalg.inv(precision)
    mean = cov @ a.T @ y / noise**2

    def log_likelihood(v):
        residual = y[None, :] - v @ a.T
        return -0.5 * np.einsum("cn,cn->c", residual, residual) / noise**2

    return log_likelihood, mean, cov


@settings(max_examples=10)
@given(
    seed=st.integers(0, 10_000),
    d=st.integers(1, 8),
    n_obs=st.integers(1, 12),
    noise=st.floats(0.3, 2.0),
)
def test_elliptical_slice_sampling_matches_the_exact_conjugate_posterior(seed, d, n_obs, noise):
    log_likelihood, mean, cov = conjugate(seed, d, n_obs, noise)
    rng = np.random.default_rng(seed + 1)
    trace = elliptical_slice(
        log_likelihood, rng.normal(size=(200, d)), burn_in=50, n_draws=20, thin=10, rng=rng
    )
    draws = trace.draws.reshape(-1, d)
    ess = effective_sample_size(trace.draws)
    assert ess > 200  # of 4,000 draws (200 chains): far fewer when the data dominate the prior
    se = np.sqrt(np.diag(cov) / ess)
    np.testing.assert_array_less(np.abs(draws.mean(axis=0) - mean), 5 * se)
    np.testing.assert_allclose(np.cov(draws.T).reshape(d, d), cov, atol=0.12 * np.diag(cov).max())
    assert 1 <= trace.evaluations < 10


def test_the_same_seed_gives_the_same_draws():
    log_likelihood, *_ = conjugate(0, 5, 4, 0.5)
    init = np.zeros((10, 5))
    runs = [
        elliptical_slice(
            log_likelihood, init, burn_in=5, n_draws=3, thin=2, rng=np.random.default_rng(9)
        ).draws
        for _ in range(2)
    ]
    np.testing.assert_array_equal(*runs)


@settings(max_examples=10)
@given(
    seed=st.integers(0, 10_000),
    d=st.integers(1, 6),
    shift=st.floats(-0.5, 0.5),
    stretch=st.floats(0.3, 1.0),
)
def test_a_gaussian_reference_near_the_posterior_leaves_it_invariant(seed, d, shift, stretch):
    # The target written as reference x exp(ratio): the draws follow the target for any
    # reference; here one shifted by up to half a posterior standard deviation and wider, as
    # the learner's are. (Any other is valid too, but one far off or narrower mixes slowly:
    # the ratio then grows outwards, and chains that start wide stay wide for many steps.)
    log_likelihood, mean, cov = conjugate(seed, d, 6, 0.5)
    precision = np.linalg.inv(cov) * stretch
    reference = Gaussian.from_precision(mean + shift * np.sqrt(np.diag(cov)), precision)

    def log_ratio(v):
        return log_likelihood(v) - 0.5 * np.einsum("cd,cd->c", v, v) - reference.log_density(v)

    rng = np.random.default_rng(seed)
    trace = elliptical_slice(
        log_ratio, rng.normal(size=(200, d)), burn_in=50, n_draws=20, thin=5, rng=rng,
        reference=reference,
    )  # fmt: skip
    draws = trace.draws.reshape(-1, d)
    se = np.sqrt(np.diag(cov) / effective_sample_size(trace.draws))
    np.testing.assert_array_less(np.abs(draws.mean(axis=0) - mean), 5 * se)
    np.testing.assert_allclose(np.cov(draws.T).reshape(d, d), cov, atol=0.15 * np.diag(cov).max())


def test_with_the_exact_posterior_as_reference_every_step_is_an_independent_draw():
    log_likelihood, mean, cov = conjugate(1, 4, 5, 0.5)
    reference = Gaussian.from_precision(mean, np.linalg.inv(cov))

    def log_ratio(v):  # constant: the reference is the target
        return log_likelihood(v) - 0.5 * np.einsum("cd,cd->c", v, v) - reference.log_density(v)

    trace = elliptical_slice(
        log_ratio, np.zeros((50, 4)), burn_in=5, n_draws=100, thin=1,
        rng=np.random.default_rng(0), reference=reference,
    )  # fmt: skip
    assert trace.evaluations < 1.05  # (almost) always accepted at the first angle
    assert effective_sample_size(trace.draws) > 2_500  # of 5,000 draws
