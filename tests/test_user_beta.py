"""A simulated user's own rationality, apart from the learner's model: finite and noiseless."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dempref.core.choice import ABOUT_EQUAL, Ranking, Strict, StrictHinge, Weak, answer_to_ranking
from dempref.errors import InputError
from dempref.users import NOISELESS, SimulatedUser

finite = st.floats(-3, 3, allow_nan=False, allow_infinity=False)


def softmax(x):
    e = np.exp(x - x.max())
    return e / e.sum()


@given(
    arrays(np.float64, (3,), elements=finite),
    arrays(np.float64, (4, 3), elements=finite),
    st.floats(0, 8),
)
def test_a_finite_user_beta_answers_as_the_model_with_that_beta(w, query, beta):
    """The user's beta replaces the choice model's, whatever the model's own beta is."""
    if not np.linalg.norm(w) > 0:
        w = np.ones(3)
    user = SimulatedUser(w, Strict(beta=0.3), rng=0, beta=beta)
    np.testing.assert_allclose(user.answer_probabilities(query), softmax(beta * query @ w))
    assert user.rationality == beta


@given(
    arrays(np.float64, (2,), elements=finite),
    arrays(np.float64, (5, 2), elements=st.integers(-3, 3).map(float)),
)
def test_a_noiseless_strict_user_picks_the_best_option_and_splits_exact_ties(w, query):
    if not np.linalg.norm(w) > 0:
        w = np.array([1.0, 0.0])
    rewards = query @ w
    best = np.flatnonzero(rewards == rewards.max())
    p = SimulatedUser(w, Strict(), rng=0, beta=math.inf).answer_probabilities(query)
    expected = np.zeros(len(query))
    expected[best] = 1 / len(best)
    np.testing.assert_allclose(p, expected, atol=1e-12)


@pytest.mark.parametrize("delta", [0.0, 0.5, 1.0, 3.0])
def test_a_noiseless_weak_user_decides_every_gap_and_answers_ties_by_the_delta_rule(delta):
    user = SimulatedUser(np.array([1.0, 0.0]), Weak(beta=1.0, delta=delta), rng=0, beta=NOISELESS)
    clear = np.array([[0.2, 5.0], [0.0, -5.0]])  # A is better by 0.2 only
    np.testing.assert_allclose(user.answer_probabilities(clear), [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(user.answer_probabilities(clear[::-1]), [0, 1, 0], atol=1e-12)
    tie = np.array([[1.0, 0.0], [1.0, 9.0]])
    side = 1 / (1 + math.exp(delta))  # the weak model at a zero reward gap, any beta
    np.testing.assert_allclose(
        user.answer_probabilities(tie), [side, side, 1 - 2 * side], atol=1e-12
    )
    # The same limit as a very rational user of the model, not a rule of its own.
    sharp = SimulatedUser(np.array([1.0, 0.0]), Weak(beta=1e6, delta=delta), rng=0)
    np.testing.assert_allclose(user.answer_probabilities(tie), sharp.answer_probabilities(tie))


def test_a_noiseless_user_ranks_by_true_reward():
    query = np.array([[0.1], [0.9], [0.5]])
    user = SimulatedUser(np.array([1.0]), Ranking(), rng=0, beta=math.inf)
    p = user.answer_probabilities(query)
    assert p.max() == pytest.approx(1.0)
    assert answer_to_ranking(int(p.argmax()), 3) == (1, 2, 0)


def test_a_noiseless_user_never_answers_wrong():
    rng = np.random.default_rng(1)
    user = SimulatedUser(np.array([0.5, -0.2, 0.2]), StrictHinge(), rng=2, beta=math.inf)
    for _ in range(200):
        user(rng.normal(size=(2, 3)))
    assert user.n_wrong == 0
    noisy = SimulatedUser(np.array([0.5, -0.2, 0.2]), Strict(), rng=2, beta=1.0)
    for _ in range(200):
        noisy(rng.normal(size=(2, 3)))
    assert noisy.n_wrong > 20  # the same questions, answered with beta = 1


def test_no_user_beta_means_the_models_beta():
    user = SimulatedUser(np.array([1.0, 0.0]), Weak(beta=2.5), rng=0)
    assert user.beta is None and user.rationality == 2.5
    q = np.array([[0.3, 0.0], [0.0, 0.0]])
    same = SimulatedUser(np.array([1.0, 0.0]), Weak(beta=2.5), rng=0, beta=2.5)
    np.testing.assert_allclose(user.answer_probabilities(q), same.answer_probabilities(q))
    assert user.answer_probabilities(q)[ABOUT_EQUAL] > 0


@pytest.mark.parametrize("bad", [-1.0, math.nan, -math.inf, "fast", True])
def test_a_bad_user_beta_is_refused_by_name(bad):
    with pytest.raises(InputError, match="simulated user's `beta`"):
        SimulatedUser(np.array([1.0]), Strict(), beta=bad)
