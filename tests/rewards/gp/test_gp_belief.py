"""The GP belief: a Gaussian prior on v, the linear belief's likelihood, elliptical slice
sampling around a Gaussian approximation; checked against a grid posterior."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from threadpoolctl import threadpool_limits

from dempref.core.belief import Belief, SamplerSettings
from dempref.core.choice import Ranking, Strict, Weak
from dempref.errors import InputError
from dempref.rewards.gp.belief import GaussianBelief, _answer_hessians
from dempref.rewards.gp.features import RandomFeatures
from dempref.rewards.gp.sampler import elliptical_slice, random_walk_metropolis
from dempref.util.diagnostics import effective_sample_size


def two_d_belief(choice=None):
    rng = np.random.default_rng(3)
    belief = GaussianBelief(
        2,
        choice or Weak(beta=2.0, delta=0.5),
        beta_demo=1.5,
        demo_normalizer=rng.normal(size=(40, 2)),
    )
    belief = belief.with_demonstrations([[1.0, 0.4]])
    for query, answer in [
        ([[1.0, 0.0], [0.0, 1.0]], 0),
        ([[0.0, 1.0], [0.5, -0.5]], 1),
        ([[0.2, 0.3], [-0.4, 0.9]], 1),
    ]:
        belief = belief.with_answer(query, answer)
    return belief


def grid_moments(log_density, half_width=5.0, step=0.01):
    xs = np.arange(-half_width, half_width + step, step)
    gx, gy = np.meshgrid(xs, xs, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    logw = log_density(pts)
    wts = np.exp(logw - logw.max())
    wts /= wts.sum()
    mean = wts @ pts
    cov = (pts - mean).T @ ((pts - mean) * wts[:, None])
    return mean, cov


@pytest.mark.parametrize("choice", [Weak(beta=2.0, delta=0.5), Strict(beta=3.0)])
def test_the_sampler_matches_a_grid_integration_of_the_posterior_in_2d(choice):
    belief = two_d_belief(choice)
    mean, cov = grid_moments(belief.log_posterior)
    samples = belief.sample(SamplerSettings(n_samples=4000, n_chains=200, thin=5), rng=7)
    assert samples.weights.shape == (4000, 2)
    se = np.sqrt(np.diag(cov) / samples.ess)
    np.testing.assert_array_less(np.abs(samples.weights.mean(axis=0) - mean), 4 * se + 1e-3)
    np.testing.assert_allclose(np.cov(samples.weights.T), cov, atol=0.1 * np.abs(cov).max())


def test_the_log_posterior_is_the_linear_beliefs_likelihood_plus_a_gaussian_prior():
    gaussian = two_d_belief()
    linear = Belief(
        2,
        gaussian.choice,
        beta_demo=gaussian.beta_demo,
        demonstrations=gaussian.demonstrations,
        demo_normalizer=gaussian.demo_normalizer,
        queries=gaussian.queries,
        answers=gaussian.answers,
    )
    v = np.array([[0.3, -0.2], [0.0, 0.5], [-0.6, 0.1]])  # inside the unit ball
    np.testing.assert_allclose(
        gaussian.log_posterior(v), linear.log_posterior(v) - 0.5 * (v**2).sum(axis=1)
    )
    assert np.isfinite(gaussian.log_posterior(np.array([[30.0, -40.0]]))).all()  # no ball


@settings(max_examples=25)
@given(
    seed=st.integers(0, 10_000),
    beta=st.floats(0.1, 8.0),
    model=st.sampled_from(["strict", "weak", "ranking"]),
)
def test_answer_hessians_match_the_analytic_second_derivatives(seed, beta, model):
    rng = np.random.default_rng(seed)
    if model == "ranking":
        choice, k = Ranking(beta=beta), 3
    else:
        choice, k = (Strict(beta=beta) if model == "strict" else Weak(beta=beta, delta=0.7)), 2
    rewards = rng.normal(size=(6, k))
    answers = rng.integers(choice.n_answers(k), size=6)
    hessians = _answer_hessians(choice, rewards, answers)
    # Reference: a finer, independent stencil on the log-probability of each answer.
    h = 1e-3
    for n in range(6):

        def f(r, n=n):
            return choice.log_probs(np.ones((1, 1)), r[None, :, None])[0, 0, answers[n]]

        for i in range(k):
            for j in range(k):
                e_i, e_j = np.eye(k)[i] * h, np.eye(k)[j] * h
                r = rewards[n]
                expected = f(r + e_i + e_j) - f(r + e_i - e_j) - f(r - e_i + e_j) + f(r - e_i - e_j)
                np.testing.assert_allclose(
                    hessians[n, i, j], expected / (4 * h * h), atol=1e-4 * max(1.0, beta**2)
                )
        # Concave in the rewards, and blind to a common shift of them.
        assert np.linalg.eigvalsh(hessians[n]).max() < 1e-6 * max(1.0, beta**2)
        np.testing.assert_allclose(hessians[n].sum(axis=1), 0, atol=1e-4 * max(1.0, beta**2))
    if model == "strict":
        a = beta * (rewards[:, 1] - rewards[:, 0])
        p = 1 / (1 + np.exp(-a))
        np.testing.assert_allclose(
            hessians[:, 0, 0], -(beta**2) * p * (1 - p), rtol=1e-4, atol=1e-6 * beta**2
        )


def test_same_seed_same_samples_and_the_warm_start_is_used():
    belief = two_d_belief()
    settings_ = SamplerSettings(n_samples=20, n_chains=10, burn_in=0, thin=1)
    a = belief.sample(settings_, rng=3)
    b = belief.sample(settings_, rng=3)
    np.testing.assert_array_equal(a.weights, b.weights)
    # One step from far-away starting states stays on their ellipses: far from the prior.
    far = np.full((10, 2), 50.0)
    warm = belief.sample(settings_, rng=3, init=far)
    assert np.abs(warm.weights).max() > 5


def test_bad_input_gives_clear_errors():
    with pytest.raises(InputError, match="does not learn the answers"):
        GaussianBelief(4, Weak(), learn=("delta",))
    with pytest.raises(InputError, match="likelihood over a trajectory set"):
        GaussianBelief(4, Weak(), demo_likelihood="paper")
    with pytest.raises(InputError, match="demo_normalizer"):
        GaussianBelief(4, Weak()).with_demonstrations(np.zeros(4))
    with pytest.raises(InputError, match="columns"):
        GaussianBelief(4, Weak()).sample(init=np.zeros((5, 3)))


def gp_posterior(n_features=200, n_answers=20, seed=0):
    """A GP belief in D = 200: one demonstration and weak answers of a nonlinear user."""
    rng = np.random.default_rng(seed)
    trajectories = rng.normal(size=(300, 4))
    z = RandomFeatures.fit(trajectories, n_features=n_features, rng=seed)
    truth = np.sin(2 * trajectories[:, 0]) + trajectories[:, 1] ** 2
    belief = GaussianBelief(
        z.n_features, Weak(beta=5.0), beta_demo=5.0, demo_normalizer=z(trajectories)
    )
    belief = belief.with_demonstrations(z(trajectories[np.argmax(truth)]))
    for _ in range(n_answers):
        i, j = rng.choice(len(trajectories), 2, replace=False)
        belief = belief.with_answer(z(trajectories[[i, j]]), int(truth[j] > truth[i]))
    return belief, z(trajectories[:20])


def test_random_walk_metropolis_does_not_mix_in_200_dimensions_where_the_slice_sampler_does():
    belief, z = gp_posterior()
    start = belief.sample(SamplerSettings(n_samples=40, n_chains=40, thin=1), rng=0).weights
    reference = belief.gaussian_approximation(start.mean(axis=0))
    steps = 100
    with threadpool_limits(limits=1, user_api="blas"):  # small products: BLAS threads only cost
        slice_trace = elliptical_slice(
            lambda v: belief.log_posterior(v) - reference.log_density(v), start, burn_in=0,
            n_draws=steps, thin=1, rng=np.random.default_rng(1), reference=reference,
        )  # fmt: skip
        evaluations = int(round(slice_trace.evaluations * steps))
        mh_trace = random_walk_metropolis(
            belief.log_likelihood, start, burn_in=300, n_draws=evaluations, thin=1,
            rng=np.random.default_rng(1),
        )  # fmt: skip
    assert 0.1 < mh_trace.acceptance_rate < 0.5  # the baseline was tuned, not broken
    # Effective draws of the rewards of 20 trajectories per likelihood evaluation.
    slice_rate = effective_sample_size(slice_trace.draws @ z.T) / evaluations
    mh_rate = effective_sample_size(mh_trace.draws @ z.T) / evaluations
    assert slice_rate > 3 * mh_rate, (slice_rate, mh_rate)  # 5.7x when written


def test_a_learned_beta_demo_matches_a_grid_of_v_and_beta_demo():
    # D = 1: (v, beta_D) is 2-D. The sampler draws u with beta_D = 6 Phi(u); the grid is
    # over beta_D itself with its uniform prior on [0, 6], so this also checks the change
    # of variables.
    rng = np.random.default_rng(2)
    belief = GaussianBelief(
        1,
        Weak(beta=2.0, delta=0.5),
        demo_normalizer=rng.normal(size=(30, 1)),
        learn=("beta_demo",),
        beta_demo_max=6.0,
    )
    assert belief.n_dim == 1  # no demonstration yet: nothing to learn beta_D from
    belief = belief.with_demonstrations([[1.5]])
    belief = belief.with_answer([[1.0], [0.0]], 0).with_answer([[0.0], [0.5]], 2)
    assert belief.n_dim == 2
    vs = np.linspace(-4, 4, 801)
    bs = np.linspace(0, 6, 601)
    gv, gb = np.meshgrid(vs, bs, indexing="ij")
    log_density = belief.log_likelihood(gv.ravel()[:, None], {"beta_demo": gb.ravel()})
    log_density -= 0.5 * gv.ravel() ** 2
    wts = np.exp(log_density - log_density.max())
    wts /= wts.sum()
    state = np.stack([gv.ravel(), gb.ravel()], axis=1)
    mean = wts @ state
    sd = np.sqrt(wts @ (state - mean) ** 2)
    samples = belief.sample(SamplerSettings(n_samples=4000, n_chains=200, thin=5), rng=7)
    assert samples.beta_demo is not None and samples.beta_demo.shape == (4000,)
    assert np.all((samples.beta_demo >= 0) & (samples.beta_demo <= 6.0))
    got = np.array([samples.weights[:, 0].mean(), samples.beta_demo.mean()])
    np.testing.assert_array_less(np.abs(got - mean), 4 * sd / np.sqrt(samples.ess) + 1e-2)
    # A warm start carries each sample's beta_D over.
    warm = belief.sample(
        SamplerSettings(n_samples=100, n_chains=100, burn_in=0), rng=1, init=samples
    )
    assert warm.beta_demo is not None and 1.0 < warm.beta_demo.mean() < 5.0
