import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dempref.core.choice import (
    ABOUT_EQUAL,
    Strict,
    Weak,
    answered_log_likelihood,
    check_answers,
    make_choice_model,
)
from dempref.errors import InputError

finite = st.floats(-5, 5, allow_nan=False, allow_infinity=False)


def weights_and_queries(k: int):
    return st.tuples(
        arrays(np.float64, (3, 2), elements=finite),
        arrays(np.float64, (4, k, 2), elements=finite),
    )


@given(weights_and_queries(2), st.floats(0, 20), st.floats(0, 5))
def test_weak_probabilities_sum_to_one(wf, beta, delta):
    w, f = wf
    p = np.exp(Weak(beta=beta, delta=delta).log_probs(w, f))
    assert p.shape == (3, 4, 3)
    np.testing.assert_allclose(p.sum(axis=2), 1.0, atol=1e-12)
    assert np.all(p >= 0)


@given(st.integers(2, 5).flatmap(weights_and_queries), st.floats(0, 20))
def test_strict_probabilities_sum_to_one_and_match_softmax(wf, beta):
    w, f = wf
    log_p = Strict(beta=beta).log_probs(w, f)
    p = np.exp(log_p)
    np.testing.assert_allclose(p.sum(axis=2), 1.0, atol=1e-12)
    # brute force softmax, one sample and query at a time
    for m in range(len(w)):
        for q in range(len(f)):
            r = beta * f[q] @ w[m]
            expected = np.exp(r - r.max()) / np.exp(r - r.max()).sum()
            np.testing.assert_allclose(p[m, q], expected, atol=1e-12)


@given(weights_and_queries(2), st.floats(0, 20))
def test_weak_with_zero_delta_equals_strict(wf, beta):
    w, f = wf
    weak = np.exp(Weak(beta=beta, delta=0.0).log_probs(w, f))
    strict = np.exp(Strict(beta=beta).log_probs(w, f))
    np.testing.assert_allclose(weak[..., :2], strict, atol=1e-12)
    assert np.all(weak[..., ABOUT_EQUAL] == 0)


def test_weak_matches_the_paper_formula():
    w = np.array([[0.3, -0.4]])
    f = np.array([[[1.0, 2.0], [-0.5, 0.7]]])
    beta, delta = 2.0, 0.7
    r = beta * f[0] @ w[0]
    p1 = 1 / (1 + np.exp(delta + r[1] - r[0]))
    p2 = 1 / (1 + np.exp(delta + r[0] - r[1]))
    expected = [p1, p2, (np.exp(2 * delta) - 1) * p1 * p2]
    np.testing.assert_allclose(np.exp(Weak(beta=beta, delta=delta).log_probs(w, f))[0, 0], expected)


@pytest.mark.parametrize("model", [Strict(beta=1e4), Weak(beta=1e4, delta=1.0), Strict(beta=1e4)])
def test_no_overflow_at_huge_beta_times_reward(model):
    w = np.array([[1.0, 0.0]])
    f = np.array([[[1.0, 0.0], [0.0, 0.0]], [[0.0, 0.0], [1.0, 0.0]], [[0.5, 0], [0.5, 0]]])
    with np.errstate(over="raise", invalid="raise", divide="raise"):
        log_p = model.log_probs(w, f)
    assert np.all(np.isfinite(log_p))
    p = np.exp(log_p)
    np.testing.assert_allclose(p.sum(axis=2), 1.0)
    assert p[0, 0, 0] == pytest.approx(1.0) and p[0, 1, 1] == pytest.approx(1.0)


def test_strict_three_options_no_overflow():
    w = np.array([[1.0, 0.0]])
    f = np.array([[[1e4, 0.0], [0.0, 0.0], [-1e4, 0.0]]])
    log_p = Strict(beta=1.0).log_probs(w, f)
    assert np.all(np.isfinite(log_p))
    assert np.exp(log_p)[0, 0, 0] == pytest.approx(1.0)


def test_per_sample_beta_and_delta_match_scalar_calls():
    rng = np.random.default_rng(0)
    w = rng.normal(size=(5, 3))
    f = rng.normal(size=(7, 2, 3))
    betas = rng.uniform(0, 3, 5)
    deltas = rng.uniform(0, 2, 5)
    joint = Weak().log_probs(w, f, beta=betas, delta=deltas)
    for m in range(5):
        single = Weak(beta=betas[m], delta=deltas[m]).log_probs(w[m : m + 1], f)
        np.testing.assert_allclose(joint[m], single[0])
    strict3 = Strict().log_probs(w, rng.normal(size=(4, 3, 3)), beta=betas)
    assert strict3.shape == (5, 4, 3)


def test_invalid_models_give_clear_errors():
    with pytest.raises(InputError, match="beta"):
        Strict(beta=-1.0)
    with pytest.raises(InputError, match="delta"):
        Weak(delta=-0.5)
    with pytest.raises(InputError, match="K = 2"):
        Weak().check_options(3)
    with pytest.raises(InputError, match="K >= 2"):
        Strict().check_options(1)
    with pytest.raises(InputError, match="query"):
        make_choice_model("ranking")


def test_answers_are_validated():
    assert check_answers(Weak(), [0, 1, ABOUT_EQUAL], 2).tolist() == [0, 1, 2]
    with pytest.raises(InputError, match="out of range"):
        check_answers(Weak(), [3], 2)
    with pytest.raises(InputError, match="out of range"):
        check_answers(Strict(), [2], 2)
    with pytest.raises(InputError, match="integers"):
        check_answers(Strict(), [0.5], 2)
    assert check_answers(Strict(), [2], 3).tolist() == [2]


@given(
    st.integers(2, 4).flatmap(weights_and_queries),
    st.sampled_from(["strict", "weak", "ranking"]),
    st.floats(0, 20),
    st.floats(0, 5),
    st.integers(0, 2**32 - 1),
    st.booleans(),
)
def test_answered_log_likelihood_equals_the_picked_log_probs(wf, name, beta, delta, seed, per):
    """The sampler's shortcut gives exactly the log-probabilities of the given answers."""
    weights, features = wf
    k = features.shape[1]
    if name == "weak" and k != 2:
        features = features[:, :2]
        k = 2
    model = {"strict": Strict(beta), "weak": Weak(beta, delta)}.get(name) or make_choice_model(
        "rank", beta=beta
    )
    rng = np.random.default_rng(seed)
    answers = rng.integers(0, model.n_answers(k), len(features))
    params = {}
    if per:  # one value per sample, as when beta and delta are learned
        params["beta"] = rng.uniform(0, 20, len(weights))
        if name == "weak":
            params["delta"] = rng.uniform(0, 5, len(weights))
    log_p = model.log_probs(weights, features, **params)
    expected = np.take_along_axis(log_p, answers[None, :, None], axis=2)[..., 0].sum(axis=1)
    got = answered_log_likelihood(model, weights, features, answers, **params)
    assert got.shape == (len(weights),)
    np.testing.assert_array_equal(got, expected)
