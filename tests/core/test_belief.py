import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import logsumexp

from dempref.core.belief import Belief, SamplerSettings
from dempref.core.choice import Strict, Weak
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
    """A 2-D belief with a demonstration and three answers; ``normalized``: False (the
    paper's form) or the name of a likelihood over a set."""
    rng = np.random.default_rng(3)
    normalizer = rng.normal(size=(40, 2)) if normalized else None
    belief = Belief(
        2,
        Weak(beta=3.0, delta=0.5),
        beta_demo=1.5,
        demo_normalizer=normalizer,
        demo_likelihood=normalized or None,
    )
    belief = belief.with_demonstrations([[1.0, 0.4]])
    for query, answer in [
        ([[1.0, 0.0], [0.0, 1.0]], 0),
        ([[0.0, 1.0], [0.5, -0.5]], 2),
        ([[0.2, 0.3], [-0.4, 0.9]], 1),
    ]:
        belief = belief.with_answer(query, answer)
    return belief


@pytest.mark.parametrize("normalized", [False, "normalized", "inclusive"])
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
    belief = Belief(
        3, Strict(), beta_demo=2.0, demo_normalizer=normalizer, demo_likelihood="normalized"
    )
    belief = belief.with_demonstrations(normalizer[[4, 9]])
    w = rng.normal(size=(5, 3)) * 0.3
    expected = [
        sum(2.0 * w_m @ normalizer[i] - logsumexp(2.0 * normalizer @ w_m) for i in (4, 9))
        for w_m in w
    ]
    np.testing.assert_allclose(belief.log_posterior(w), expected)


def test_inclusive_demonstration_likelihood_is_a_choice_among_the_set_and_itself():
    # Brute force: each demonstration is one choice among S and itself, by softmax.
    rng = np.random.default_rng(1)
    normalizer = rng.normal(size=(30, 3))
    demos = rng.normal(size=(2, 3)) * 3  # far outside the set, as optimized ones can be
    belief = Belief(3, Strict(), beta_demo=2.0, demo_normalizer=normalizer)
    assert belief.demo_likelihood == "inclusive"
    belief = belief.with_demonstrations(demos)
    w = rng.normal(size=(5, 3)) * 0.3
    expected = []
    for w_m in w:
        total = 0.0
        for demo in demos:
            options = np.vstack([normalizer, demo])
            total += 2.0 * demo @ w_m - logsumexp(2.0 * options @ w_m)
        expected.append(total)
    np.testing.assert_allclose(belief.log_posterior(w), expected, rtol=1e-6, atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    beta_demo=st.floats(0.0, 1e4),
    scale=st.floats(0.1, 100.0),
)
def test_the_inclusive_term_is_a_probability_and_saturates(seed, beta_demo, scale):
    # At most log 1 = 0 for every w, finite for any beta_D R (log space), and a
    # demonstration better than every alternative by a margin m loses at most
    # N exp(-beta_D m) of it: it says which way is better, never how much.
    rng = np.random.default_rng(seed)
    normalizer = rng.normal(size=(20, 2))
    w = rng.normal(size=(7, 2))
    w /= np.maximum(1.0, np.linalg.norm(w, axis=1))[:, None]
    demo = rng.normal(size=2) * scale
    belief = Belief(2, Strict(), beta_demo=beta_demo, demo_normalizer=normalizer)
    log_p = belief.with_demonstrations(demo).log_demo_likelihood(w)
    assert np.all(np.isfinite(log_p)) and np.all(log_p <= 1e-6)
    margin = w @ demo - (normalizer @ w.T).max(axis=0)
    bound = len(normalizer) * np.exp(-beta_demo * np.maximum(margin, 0))
    better = margin > 0
    np.testing.assert_array_less(-log_p[better], bound[better] * 1.1 + 1e-5)


def test_a_demonstration_far_outside_the_set_pulls_the_normalized_term_and_not_the_inclusive():
    # S: trajectories around (0, 0); the demonstration is far out along x and a little
    # along y. Under the normalized term the log-likelihood keeps growing with how far
    # the demonstration beats S, so it peaks at w = (1, 0) whatever the person wants;
    # the inclusive term is flat (about 0) wherever the demonstration is the best.
    rng = np.random.default_rng(0)
    normalizer = rng.normal(size=(200, 2)) * 0.3
    demo = np.array([10.0, 1.0])
    w = np.array([[1.0, 0.0], [0.6, 0.8]])  # both make the demonstration the best
    normalized = Belief(
        2, Strict(), beta_demo=5.0, demo_normalizer=normalizer, demo_likelihood="normalized"
    ).with_demonstrations(demo)
    inclusive = Belief(2, Strict(), beta_demo=5.0, demo_normalizer=normalizer)
    inclusive = inclusive.with_demonstrations(demo)
    gap_normalized = np.diff(normalized.log_demo_likelihood(w))[0]
    gap_inclusive = np.diff(inclusive.log_demo_likelihood(w))[0]
    assert gap_normalized < -10  # e^10 times less likely, though equally consistent
    assert abs(gap_inclusive) < 1e-6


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
    over_set = {"normalized": [], "inclusive": []}
    paper_m = []
    for angle in rng.uniform(0, 2 * np.pi, 8):
        true_w = np.array([np.cos(angle), np.sin(angle)])
        demo = features[np.argmax(features @ true_w)]
        paper = Belief(2, Strict(), beta_demo=5.0, demo_likelihood="paper")
        paper_m.append(_grid_mean_direction(paper.with_demonstrations(demo)) @ true_w)
        for likelihood, found in over_set.items():
            belief = Belief(
                2, Strict(), beta_demo=5.0, demo_normalizer=features, demo_likelihood=likelihood
            )
            found.append(_grid_mean_direction(belief.with_demonstrations(demo)) @ true_w)
    for found in over_set.values():
        assert np.mean(found) > np.mean(paper_m)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), shift=st.lists(st.floats(-5, 5), min_size=3, max_size=3))
def test_the_normalized_likelihood_ignores_a_common_offset_of_the_features(seed, shift):
    rng = np.random.default_rng(seed)
    features = rng.normal(size=(40, 3))
    demos = features[[3, 7]]
    w = rng.normal(size=(6, 3)) * 0.4
    shifted = np.asarray(shift)

    for likelihood in ("normalized", "inclusive"):

        def log_p(offset, likelihood=likelihood):
            belief = Belief(
                3,
                Strict(),
                beta_demo=2.0,
                demo_normalizer=features + offset,
                demo_likelihood=likelihood,
            )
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
    assert Belief(2, Strict(), demo_normalizer=np.ones((3, 2))).demo_likelihood == "inclusive"
    assert Belief(2, Strict()).demo_likelihood == "paper"
    assert Belief(2, Strict()).beta_demo == 1.0
    # The inclusive likelihood learns beta_D unless given one; the others have a number.
    inclusive = Belief(2, Strict(), demo_normalizer=np.ones((3, 2)))
    assert inclusive.beta_demo is None and inclusive.learn == ("beta_demo",)
    fixed = Belief(2, Strict(), demo_normalizer=np.ones((3, 2)), beta_demo=2.0)
    assert fixed.beta_demo == 2.0 and fixed.learn == ()
    normalized = Belief(2, Strict(), demo_normalizer=np.ones((3, 2)), demo_likelihood="normalized")
    assert normalized.beta_demo == 5.0 and normalized.learn == ()


def test_joint_sampling_of_beta_demo_matches_a_grid():
    # d = 1: the state (w, beta_D) is 2-D, so the grid is exact enough. A demonstration
    # that beats most of the set, and two answers.
    rng = np.random.default_rng(4)
    normalizer = rng.normal(size=(25, 1))
    belief = Belief(
        1, Weak(beta=2.0), demo_normalizer=normalizer, learn=("beta_demo",), beta_demo_max=6.0
    )
    belief = belief.with_demonstrations([[1.2]])
    belief = belief.with_answer([[1.0], [0.0]], 0).with_answer([[0.2], [0.0]], 2)
    assert belief.n_dim == 2 and belief.learned == ("beta_demo",)
    ws = np.linspace(-1, 1, 401)
    bs = np.linspace(0, 6, 601)
    gw, gb = np.meshgrid(ws, bs, indexing="ij")
    state = np.stack([gw.ravel(), gb.ravel()], axis=1)
    logw = belief.log_posterior(state)
    wts = np.exp(logw - logw.max())
    wts /= wts.sum()
    mean = wts @ state
    samples = belief.sample(
        SamplerSettings(n_samples=4000, n_chains=200, burn_in=400, thin=10), rng=5
    )
    assert samples.beta_demo is not None and samples.beta_demo.shape == (4000,)
    assert np.all((samples.beta_demo >= 0) & (samples.beta_demo <= 6.0))
    assert samples.choice_params() == {}  # beta_D is not a parameter of the answers
    got = np.array([samples.weights[:, 0].mean(), samples.beta_demo.mean()])
    sd = np.sqrt(wts @ (state - mean) ** 2)
    np.testing.assert_array_less(np.abs(got - mean), 4 * sd / np.sqrt(samples.ess) + 1e-3)


def test_a_learned_beta_demo_is_the_demonstrations_rationality_and_waits_for_one():
    normalizer = np.random.default_rng(0).normal(size=(30, 2))
    learned = Belief(2, Weak(), demo_normalizer=normalizer)  # the inclusive default
    assert learned.learn == ("beta_demo",)
    fixed = Belief(2, Weak(), demo_normalizer=normalizer, beta_demo=5.0)
    # Without a demonstration there is nothing to learn it from: the same samples as a
    # belief that does not learn it.
    a, b = learned.sample(rng=3), fixed.sample(rng=3)
    np.testing.assert_array_equal(a.weights, b.weights)
    assert a.beta_demo is None and learned.n_dim == 2
    # With one, it joins the state; warm-started from samples without it, it is drawn
    # from its prior.
    shown = learned.with_demonstrations(normalizer[0] + 2.0)
    assert shown.n_dim == 3
    warm = shown.sample(rng=3, init=a)
    assert warm.beta_demo is not None and warm.weights.shape == (100, 2)
    # The log-likelihood is the fixed-beta_D one at each chain's own beta_D.
    w = np.array([[0.3, 0.4], [-0.5, 0.1]])
    for beta in (0.5, 3.0):
        at = replace_beta(shown, beta)
        np.testing.assert_allclose(
            shown.log_likelihood(w, {"beta_demo": np.full(2, beta)}), at.log_likelihood(w)
        )


def replace_beta(belief, beta):
    from dataclasses import replace

    return replace(belief, beta_demo=beta, learn=())


def test_a_learned_beta_demo_needs_a_likelihood_over_a_set():
    with pytest.raises(InputError, match="paper"):
        Belief(2, Weak(), demo_likelihood="paper", learn=("beta_demo",))
    with pytest.raises(InputError, match="twice"):
        Belief(2, Weak(), learn=("delta", "delta"))
    with pytest.raises(InputError, match="beta_demo_max"):
        Belief(2, Weak(), beta_demo_max=0.0)
    with pytest.raises(InputError, match="give one of them"):
        Belief(2, Weak(), beta_demo=2.0, learn=("beta_demo",))
    with pytest.raises(InputError, match="each chain's beta_demo"):
        Belief(2, Weak(), demo_normalizer=np.ones((3, 2))).with_demonstrations(
            [1.0, 0.0]
        ).log_demo_likelihood(np.zeros((1, 2)))
