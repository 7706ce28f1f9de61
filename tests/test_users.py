import numpy as np
import pytest

from dempref.core.choice import ABOUT_EQUAL, Strict, Weak
from dempref.core.metrics import alignment
from dempref.errors import InputError
from dempref.users import SimulatedUser


def test_answers_follow_the_choice_model():
    query = np.array([[0.5, 0.0], [0.0, 0.0]])
    user = SimulatedUser(np.array([1.0, 0.0]), Weak(beta=2.0, delta=0.5), rng=0)
    expected = user.answer_probabilities(query)
    answers = np.array([user(query) for _ in range(6000)])
    freq = np.bincount(answers, minlength=3) / len(answers)
    np.testing.assert_allclose(freq, expected, atol=0.02)
    assert user.n_about_equal == int((answers == ABOUT_EQUAL).sum())
    assert user.n_wrong == int((answers == 1).sum())


def test_wrong_answers_and_ties():
    user = SimulatedUser(np.array([0.0, 1.0]), Strict(), rng=0)
    q = np.array([[0.0, 1.0], [0.0, 2.0], [0.0, 2.0]])
    assert user.is_wrong(q, 0) and not user.is_wrong(q, 1) and not user.is_wrong(q, 2)


def test_random_users_are_on_the_unit_sphere_and_seeded():
    a = SimulatedUser.random(5, Strict(), rng=3)
    b = SimulatedUser.random(5, Strict(), rng=3)
    np.testing.assert_array_equal(a.weights, b.weights)
    assert np.linalg.norm(a.weights) == pytest.approx(1.0)
    q = np.random.default_rng(0).normal(size=(2, 5))
    assert [a(q) for _ in range(20)] == [b(q) for _ in range(20)]


def test_best_trajectories_are_the_demonstrations():
    user = SimulatedUser(np.array([1.0, -1.0]), Strict(), rng=0)
    f = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 3.0], [1.0, -1.0]])
    assert user.best_trajectories(f, 2).tolist() == [1, 3]
    with pytest.raises(InputError, match="cannot demonstrate"):
        user.best_trajectories(f, 5)
    with pytest.raises(InputError, match="zero vector"):
        SimulatedUser(np.zeros(2), Strict())


def test_alignment():
    w = np.array([1.0, 0.0])
    assert alignment(w, np.array([[2.0, 0.0], [0.0, 1.0]])) == pytest.approx(0.5)
    assert alignment(w * 3, np.array([[-1.0, 0.0]])) == pytest.approx(-1.0)
    with pytest.raises(InputError, match="d = 3"):
        alignment(w, np.zeros((2, 3)))
