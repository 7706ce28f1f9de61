import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import logsumexp

from dempref.belief import Belief, SamplerSettings
from dempref.choice import Strict, Weak
from dempref.errors import InputError


def grid_moments(log_density, step=0.004):
    xs = np.arange(-1, 1 + step, step)
    gx, gy = np.meshgrid(xs, xs, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    pts = pts[(pts**2).sum(axis=1) <= 1]
    logw = log_density(pts)
    wts = np.exp(logw - logw.max())
    wts /= wts.sum()
    mean = wts @ pts
    cov = (pts - mean).T @ ((pts - mean) * wts[:, None])
    return mean, cov


def two_d_belief(normalized=False):
    rng = np.random.default_rng(3)
    normalizer = rng.normal(size=(40, 2)) if normalized else None
    belief = Belief(2, Weak(beta=3.0, delta=0.5), beta_demo=1.5, demo_normalizer=normalizer)
    belief = belief.with_demonstrations([[1.0, 0.4]])
    for query, answer in [
        ([[1.0, 0.0], [0.0, 1.0]], 0),
        ([[0.0, 1.0], [0.5, -0.5]], 2),
        ([[0.2, 0.3], [-0.4, 0.9]], 1),
    ]:
        belief = belief.with_answer(query, answer)
    return belief


@pytest.mark.parametrize("normalized", [False, True])
def test_sampler_matches_a_grid_integration_of_the_posterior_in_2d(normalized):
    belief = two_d_belief(normalized)
    mean, cov = grid_moments(belief.log_posterior)
    settings = SamplerSettings(n_samples=4000, n_chains=200, burn_in=400, thin=10)
    samples = belief.sample(settings, rng=7)
    assert samples.weights.shape == (4000, 2)
    assert 0.15 < samples.acceptance_rate < 0.6
    se = np.sqrt(np.diag(cov) / samples.ess)
    np.testing.assert_array_less(np.abs(samples.weights.mean(axis=0) - mean), 4 * se + 1e-3)
    np.testing.assert_allclose(np.cov(samples.weights.T), cov, atol=0.15 * np.abs(cov).max())


def test_the_log_posterior_is_the_papers_formula():
    belief = two_d_belief()
    w = np.array([[0.3, -0.2], [0.0, 0.5], [0.8, 0.7]])
    expected = 1.5 * w @ np.array([1.0, 0.4])
    log_p = Weak(beta=3.0, delta=0.5).log_probs(w, belief.queries)
    expected = expected + log_p[:, np.arange(3), belief.answers].sum(axis=1)
    out = belief.log_posterior(w)
    np.testing.assert_allclose(out[:2], expected[:2])
    assert out[2] == -np.inf  # outside the unit ball


def test_normalized_demonstration_likelihood():
    rng = np.random.default_rng(0)
    normalizer = rng.normal(size=(30, 3))
    belief = Belief(3, Strict(), beta_demo=2.0, demo_normalizer=normalizer)
    belief = belief.with_demonstrations(normalizer[[4, 9]])
    w = rng.normal(size=(5, 3)) * 0.3
    expected = [
        sum(2.0 * w_m @ normalizer[i] - logsumexp(2.0 * normalizer @ w_m) for i in (4, 9))
        for w_m in w
    ]
    np.testing.assert_allclose(belief.log_posterior(w), expected)


def test_same_seed_same_samples_and_warm_start():
    belief = two_d_belief()
    a = belief.sample(rng=11)
    b = belief.sample(rng=11)
    np.testing.assert_array_equal(a.weights, b.weights)
    c = belief.sample(rng=12)
    assert not np.array_equal(a.weights, c.weights)
    warm = belief.sample(rng=11, init=a)
    assert warm.weights.shape == (100, 2)
    assert np.all(np.linalg.norm(warm.weights, axis=1) <= 1)


def test_joint_sampling_of_delta_matches_a_grid():
    # d = 1: the state (w, delta) is 2-D, so the grid is exact enough.
    belief = Belief(1, Weak(beta=4.0), learn=("delta",), delta_max=3.0)
    for query, answer in [
        ([[1.0], [0.0]], 0),
        ([[0.3], [0.0]], 2),
        ([[0.0], [0.8]], 1),
        ([[0.5], [0.0]], 2),
        ([[1.0], [-1.0]], 0),
    ]:
        belief = belief.with_answer(query, answer)
    ws = np.linspace(-1, 1, 401)
    ds = np.linspace(0, 3, 601)
    gw, gd = np.meshgrid(ws, ds, indexing="ij")
    state = np.stack([gw.ravel(), gd.ravel()], axis=1)
    logw = belief.log_posterior(state)
    wts = np.exp(logw - logw.max())
    wts /= wts.sum()
    mean = wts @ state
    samples = belief.sample(
        SamplerSettings(n_samples=4000, n_chains=200, burn_in=400, thin=10), rng=5
    )
    assert samples.delta is not None and samples.delta.shape == (4000,)
    assert np.all(samples.delta >= 0) and np.all(samples.delta <= 3.0)
    got = np.array([samples.weights[:, 0].mean(), samples.delta.mean()])
    sd = np.sqrt(wts @ (state - mean) ** 2)
    np.testing.assert_array_less(np.abs(got - mean), 4 * sd / np.sqrt(samples.ess) + 1e-3)


def test_learning_beta_with_strict_queries():
    belief = Belief(2, Strict(), learn=("beta",), beta_max=6.0)
    belief = belief.with_answer([[1.0, 0.0], [0.0, 0.0]], 0)
    samples = belief.sample(rng=0)
    assert samples.beta is not None and np.all((samples.beta >= 0) & (samples.beta <= 6))
    assert set(samples.choice_params()) == {"beta"}


def test_diagnostics_name_the_fix():
    belief = two_d_belief()
    bad = belief.sample(SamplerSettings(proposal_scale=50.0, adapt=False), rng=0)
    assert any("proposal_scale" in d.message for d in bad.diagnostics)


def test_bad_input_gives_clear_errors():
    belief = Belief(2, Weak())
    with pytest.raises(InputError, match="d = 2"):
        belief.with_demonstrations([[1.0, 2.0, 3.0]])
    with pytest.raises(InputError, match="NaN"):
        belief.with_demonstrations([[np.nan, 1.0]])
    with pytest.raises(InputError, match="out of range"):
        belief.with_answer([[1.0, 0.0], [0.0, 1.0]], 3)
    with pytest.raises(InputError, match="K = 2"):
        belief.with_answer([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]], 0)
    with pytest.raises(InputError, match="weak"):
        Belief(2, Strict(), learn=("delta",))
    with pytest.raises(InputError, match="beta_demo"):
        Belief(2, Weak(), beta_demo=-1.0)
    with pytest.raises(InputError, match="multiple of `n_chains`"):
        SamplerSettings(n_samples=100, n_chains=30)


def _grid_mean_direction(belief, step=0.02):
    mean, _ = grid_moments(belief.log_posterior, step=step)
    return mean / np.linalg.norm(mean)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**31 - 1), offset=st.floats(2.0, 6.0))
def test_the_normalized_prior_points_closer_to_the_true_weights_than_the_papers(seed, offset):
    # A random trajectory set whose features are not centred (as a domain's are not), and
    # users whose demonstration is their best trajectory of the set. The paper's term peaks
    # at the demonstration's own direction, which the offset pulls away from w*. (For one
    # user the normalized prior only knows that w* lies in the cone where the demonstration
    # is best, and can lose by chance; over users of the same set it must win.)
    rng = np.random.default_rng(seed)
    shift = rng.normal(size=2)
    shift *= offset / np.linalg.norm(shift)
    features = rng.normal(size=(150, 2)) * rng.uniform(0.5, 1.5, 2) + shift
    normalized_m, paper_m = [], []
    for angle in rng.uniform(0, 2 * np.pi, 8):
        true_w = np.array([np.cos(angle), np.sin(angle)])
        demo = features[np.argmax(features @ true_w)]
        paper = Belief(2, Strict(), beta_demo=5.0, demo_likelihood="paper")
        normalized = Belief(2, Strict(), beta_demo=5.0, demo_normalizer=features)
        normalized_m.append(_grid_mean_direction(normalized.with_demonstrations(demo)) @ true_w)
        paper_m.append(_grid_mean_direction(paper.with_demonstrations(demo)) @ true_w)
    assert np.mean(normalized_m) > np.mean(paper_m)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), shift=st.lists(st.floats(-5, 5), min_size=3, max_size=3))
def test_the_normalized_likelihood_ignores_a_common_offset_of_the_features(seed, shift):
    rng = np.random.default_rng(seed)
    features = rng.normal(size=(40, 3))
    demos = features[[3, 7]]
    w = rng.normal(size=(6, 3)) * 0.4
    shifted = np.asarray(shift)

    def log_p(offset):
        belief = Belief(3, Strict(), beta_demo=2.0, demo_normalizer=features + offset)
        return belief.with_demonstrations(demos + offset).log_posterior(w)

    # Exact in exact arithmetic; the log-partition runs in float32 (about 1e-6 relative).
    np.testing.assert_allclose(log_p(shifted), log_p(np.zeros(3)), rtol=1e-5, atol=1e-4)


def test_the_normalized_likelihood_needs_a_set_and_the_paper_form_refuses_one():
    with pytest.raises(InputError, match="demo_normalizer"):
        Belief(2, Strict(), demo_likelihood="normalized").with_demonstrations([1.0, 0.0])
    with pytest.raises(InputError, match="paper"):
        Belief(2, Strict(), demo_likelihood="paper", demo_normalizer=np.ones((3, 2)))
    with pytest.raises(InputError, match="demo_likelihood"):
        Belief(2, Strict(), demo_likelihood="boltzmann")
    assert Belief(2, Strict(), demo_normalizer=np.ones((3, 2))).demo_likelihood == "normalized"
    assert Belief(2, Strict()).demo_likelihood == "paper"
    assert Belief(2, Strict()).beta_demo == 1.0
    assert Belief(2, Strict(), demo_normalizer=np.ones((3, 2))).beta_demo == 5.0
