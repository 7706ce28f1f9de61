import numpy as np
import pytest
from scipy.special import logsumexp

from dempref.core.belief import SamplerSettings
from dempref.core.irl import bayesian_irl, irl_belief
from dempref.errors import InputError


def grid_posterior(demos, trajectories, beta, n=301):
    axis = np.linspace(-1, 1, n)
    w = np.stack(np.meshgrid(axis, axis), axis=-1).reshape(-1, 2)
    w = w[np.einsum("ij,ij->i", w, w) <= 1]
    log_post = beta * w @ demos.sum(axis=0) - len(demos) * logsumexp(
        beta * w @ trajectories.T, axis=1
    )
    p = np.exp(log_post - log_post.max())
    return w, p / p.sum()


def test_posterior_in_2d_matches_a_grid_computation():
    rng = np.random.default_rng(0)
    trajectories = rng.normal(size=(40, 2))
    demos = trajectories[np.argsort(-(trajectories @ [0.8, 0.6]))[:3]]
    beta = 3.0
    samples = bayesian_irl(
        demos,
        trajectories,
        beta=beta,
        settings=SamplerSettings(n_samples=3000, n_chains=30, thin=5, burn_in=400),
        rng=1,
    )
    w, p = grid_posterior(demos, trajectories, beta)
    mean = p @ w
    second = np.einsum("n,ni,nj->ij", p, w, w)
    np.testing.assert_allclose(samples.weights.mean(axis=0), mean, atol=0.04)
    np.testing.assert_allclose(
        np.einsum("ni,nj->ij", samples.weights, samples.weights) / samples.n_samples,
        second,
        atol=0.04,
    )
    assert samples.mean_direction() @ np.array([0.8, 0.6]) > 0.8


def test_the_normalizer_makes_a_mediocre_demonstration_informative_of_the_alternatives():
    # Every trajectory is better along x than the demonstration, so the demonstrator must
    # dislike x: the unnormalized (paper) prior would say the opposite (demo x = +1 > 0).
    trajectories = np.array([[2.0, 0.0], [3.0, 0.0], [1.0, 0.0], [1.5, 0.0]])
    demos = np.array([[1.0, 0.0]])
    samples = bayesian_irl(
        demos, trajectories, beta=5.0, settings=SamplerSettings(n_samples=400, n_chains=20), rng=0
    )
    assert samples.weights[:, 0].mean() < 0


def test_irl_inputs_are_checked():
    with pytest.raises(InputError, match="`demonstrations` have d = 3 features"):
        irl_belief(np.ones((2, 3)), np.ones((5, 2)))
    with pytest.raises(InputError, match="`trajectory_sample` must be a 2-D array"):
        irl_belief(np.ones((2, 2)), np.ones(5))
    with pytest.raises(InputError, match="`beta` must be a finite number >= 0"):
        irl_belief(np.ones((2, 2)), np.ones((5, 2)), beta=-1.0)
    belief = irl_belief(np.ones(2), np.ones((5, 2)))
    assert belief.demonstrations.shape == (1, 2)
