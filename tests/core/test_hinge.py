"""The authors' hinge likelihood (strict-hinge) against brute-force computations."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dempref.core.belief import Belief, SamplerSettings
from dempref.core.choice import StrictHinge, answered_log_likelihood, make_choice_model
from dempref.errors import InputError
from dempref.learner_spec import LearnerSpec

finite = st.floats(-4, 4, allow_nan=False, allow_infinity=False)


@given(
    arrays(np.float64, (3, 2), elements=finite),
    arrays(np.float64, (5, 2, 2), elements=finite),
    st.lists(st.integers(0, 1), min_size=5, max_size=5),
    st.floats(0, 20),
)
def test_the_answers_log_likelihood_is_the_hinge_written_out(w, f, answers, beta):
    model = StrictHinge(beta=beta)
    found = answered_log_likelihood(model, w, f, np.array(answers))
    expected = np.zeros(len(w))
    for m in range(len(w)):
        for q, a in enumerate(answers):
            chosen, other = f[q, a] @ w[m], f[q, 1 - a] @ w[m]
            expected[m] += min(0.0, beta * (chosen - other))
    np.testing.assert_allclose(found, expected, atol=1e-9)


@given(
    arrays(np.float64, (3, 2), elements=finite),
    arrays(np.float64, (5, 2, 2), elements=finite),
    st.floats(0, 20),
)
def test_the_predictive_probabilities_are_the_hinge_normalized(w, f, beta):
    p = np.exp(StrictHinge(beta=beta).log_probs(w, f))
    gap = beta * np.einsum("md,nd->mn", w, f[:, 1] - f[:, 0])
    hinge = np.stack([np.minimum(1, np.exp(-gap)), np.minimum(1, np.exp(gap))], axis=-1)
    np.testing.assert_allclose(p, hinge / hinge.sum(axis=-1, keepdims=True), atol=1e-12)
    np.testing.assert_allclose(p.sum(axis=-1), 1.0, atol=1e-12)


def test_no_overflow_for_huge_gaps():
    w = np.array([[1.0, 0.0]])
    f = np.array([[[1e6, 0.0], [-1e6, 0.0]]])
    log_p = StrictHinge(beta=1e3).log_probs(w, f)
    assert np.all(np.isfinite(log_p)) and log_p[0, 0, 0] == 0.0
    assert answered_log_likelihood(StrictHinge(beta=1e3), w, f, np.array([1]))[0] == -2e9


def test_the_belief_under_the_hinge_matches_a_grid_posterior():
    """The sampler's mean direction against a fine grid over the unit disk."""
    rng = np.random.default_rng(0)
    queries = rng.normal(size=(6, 2, 2))
    answers = np.array([0, 1, 0, 0, 1, 0])
    model = StrictHinge(beta=5.0)
    belief = Belief(2, model)
    for q, a in zip(queries, answers, strict=True):
        belief = belief.with_answer(q, int(a))
    samples = belief.sample(SamplerSettings(n_samples=4000, n_chains=40, thin=5), rng=1)
    xs = np.linspace(-1, 1, 401)
    grid = np.stack(np.meshgrid(xs, xs), axis=-1).reshape(-1, 2)
    grid = grid[np.linalg.norm(grid, axis=1) < 1]
    log_post = answered_log_likelihood(model, grid, queries, answers)
    weights = np.exp(log_post - log_post.max())
    expected = (weights[:, None] * grid).sum(axis=0) / weights.sum()
    np.testing.assert_allclose(samples.weights.mean(axis=0), expected, atol=0.03)
    # Not the posterior of the normalized probabilities: that one differs here.
    log_norm = np.take_along_axis(model.log_probs(grid, queries), answers[None, :, None], axis=2)[
        ..., 0
    ].sum(axis=1)
    other = np.exp(log_norm - log_norm.max())
    normalized_mean = (other[:, None] * grid).sum(axis=0) / other.sum()
    assert np.abs(normalized_mean - expected).max() > 0.01


def test_strict_hinge_is_a_registered_two_option_model():
    model = make_choice_model("strict-hinge", beta=5.0)
    assert isinstance(model, StrictHinge) and model.n_answers(2) == 2
    with pytest.raises(InputError, match="exactly K = 2"):
        model.log_probs(np.ones((1, 2)), np.ones((1, 3, 2)))
    spec = LearnerSpec(choice="strict-hinge", beta=5.0)
    assert LearnerSpec.from_json(spec.to_json()) == spec
    assert spec.choice_model() == model
