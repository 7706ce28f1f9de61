import itertools
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dempref.cli import main
from dempref.core.belief import Belief, SamplerSettings
from dempref.core.choice import (
    CHOICE_MODELS,
    Ranking,
    Strict,
    Weak,
    answer_to_ranking,
    check_answers,
    make_choice_model,
    permutations,
    ranking_to_answer,
)
from dempref.errors import InputError
from dempref.queries.tuples import trajectory_tuples, tuple_query_set
from dempref.users import SimulatedUser

finite = st.floats(-3, 3, allow_nan=False, allow_infinity=False)


def brute_force_plackett_luce(w, query, beta):
    """P(ranking) as the literal product of the successive strict choices."""
    rewards = beta * (query @ w)
    out = []
    for ranking in itertools.permutations(range(len(query))):
        p = 1.0
        for i, option in enumerate(ranking):
            rest = [rewards[j] for j in ranking[i:]]
            p *= np.exp(rewards[option]) / np.sum(np.exp(rest))
        out.append(p)
    return np.array(out)


@given(
    arrays(np.float64, (4, 3), elements=finite),
    st.integers(2, 4),
    st.integers(0, 10_000),
    st.floats(0, 5),
)
def test_each_likelihood_sums_to_one_over_its_answers(w, k, seed, beta):
    f = np.random.default_rng(seed).normal(size=(3, k, 3)) * 2
    models = [Strict(beta=beta), Ranking(beta=beta)]
    if k == 2:
        models.append(Weak(beta=beta, delta=0.7))
    for model in models:
        log_p = model.log_probs(w, f)
        assert log_p.shape == (4, 3, model.n_answers(k))
        np.testing.assert_allclose(np.exp(log_p).sum(axis=2), 1.0, atol=1e-12)


@given(arrays(np.float64, (5, 3), elements=finite), arrays(np.float64, (4, 2, 3), elements=finite))
def test_ranking_with_two_options_is_the_strict_model(w, f):
    np.testing.assert_allclose(
        Ranking(beta=1.7).log_probs(w, f), Strict(beta=1.7).log_probs(w, f), atol=1e-12
    )


@given(
    arrays(np.float64, (3, 2), elements=finite),
    st.integers(2, 4),
    st.integers(0, 10_000),
    st.floats(0, 4),
)
def test_plackett_luce_matches_the_brute_force_product(w, k, seed, beta):
    f = np.random.default_rng(seed).normal(size=(2, k, 2))
    p = np.exp(Ranking(beta=beta).log_probs(w, f))
    for m in range(len(w)):
        for q in range(len(f)):
            np.testing.assert_allclose(
                p[m, q], brute_force_plackett_luce(w[m], f[q], beta), atol=1e-12
            )


def test_ranking_is_computed_in_log_space():
    w = np.array([[1.0, 0.0]])
    f = np.array([[[1e4, 0.0], [0.0, 0.0], [-1e4, 0.0]]])
    log_p = Ranking(beta=1.0).log_probs(w, f)
    assert np.all(np.isfinite(log_p))
    assert log_p[0, 0, ranking_to_answer([0, 1, 2])] == pytest.approx(0.0, abs=1e-9)


def test_per_sample_beta_for_rankings():
    rng = np.random.default_rng(0)
    w, f = rng.normal(size=(3, 2)), rng.normal(size=(2, 3, 2))
    betas = np.array([0.5, 1.0, 2.0])
    joint = Ranking().log_probs(w, f, beta=betas)
    for m, b in enumerate(betas):
        np.testing.assert_allclose(joint[m], Ranking(beta=b).log_probs(w[m : m + 1], f)[0])


@given(st.integers(2, 5), st.data())
def test_ranking_encoding_roundtrips_in_itertools_order(k, data):
    answer = data.draw(st.integers(0, math.factorial(k) - 1))
    ranking = answer_to_ranking(answer, k)
    assert ranking == list(itertools.permutations(range(k)))[answer]
    assert ranking_to_answer(ranking) == answer
    assert tuple(permutations(k)[answer]) == ranking


def test_ranking_encoding_errors_name_the_argument():
    with pytest.raises(InputError, match="`ranking` must list every option index"):
        ranking_to_answer([0, 0, 1])
    with pytest.raises(InputError, match=r"`answer` must be an integer in 0 \.\. 5"):
        answer_to_ranking(6, 3)
    with pytest.raises(InputError, match="ranking queries need 2 <= K <= 6"):
        Ranking().check_options(7)
    with pytest.raises(InputError, match="ranking's index"):
        check_answers(Ranking(), [6], 3)


def test_rank_is_registered_and_the_belief_learns_from_rankings():
    assert CHOICE_MODELS["rank"] is Ranking
    model = make_choice_model("rank", beta=2.0)
    assert model == Ranking(beta=2.0)
    with pytest.raises(InputError, match="no parameter 'delta'"):
        make_choice_model("rank", beta=2.0, delta=1.0)  # a ranking has no About Equal
    w_true = np.array([1.0, 0.0])
    belief = Belief(2, model)
    query = np.array([[1.0, 0.0], [0.0, 0.0], [-1.0, 0.0]])
    for _ in range(6):
        belief = belief.with_answer(query, ranking_to_answer([0, 1, 2]))
    samples = belief.sample(SamplerSettings(n_samples=200, n_chains=20), rng=0)
    assert samples.mean_direction() @ w_true > 0.9


def test_simulated_user_judges_a_ranking_by_its_top_option():
    user = SimulatedUser(np.array([1.0, 0.0]), Ranking(beta=0.0), rng=0)
    query = np.array([[1.0, 0.0], [0.0, 0.0], [-1.0, 0.0]])
    assert not user.is_wrong(query, ranking_to_answer([0, 2, 1]))
    assert user.is_wrong(query, ranking_to_answer([1, 0, 2]))
    answers = [user(query) for _ in range(30)]
    assert max(answers) <= 5
    assert user.n_wrong == sum(answer_to_ranking(a, 3)[0] != 0 for a in answers)


def test_trajectory_tuples_are_distinct_sorted_and_seeded():
    all_tuples = trajectory_tuples(6, 3, n_tuples=100)
    assert len(all_tuples) == math.comb(6, 3)
    drawn = trajectory_tuples(40, 4, n_tuples=500, rng=3)
    assert drawn.shape == (500, 4)
    assert np.all(np.diff(drawn, axis=1) > 0)
    assert len(np.unique(drawn, axis=0)) == 500
    np.testing.assert_array_equal(drawn, trajectory_tuples(40, 4, n_tuples=500, rng=3))
    with pytest.raises(InputError, match="at least 4 trajectories"):
        trajectory_tuples(3, 4)
    with pytest.raises(InputError, match="`k` must be an integer >= 2"):
        trajectory_tuples(5, 1)


def test_tuple_query_set_holds_the_trajectories_features():
    features = np.random.default_rng(0).normal(size=(10, 3))
    query_set, tuples = tuple_query_set(features, 3, n_tuples=50, rng=1, names=["a", "b", "c"])
    assert query_set.n_options == 3 and query_set.n_queries == 50
    np.testing.assert_array_equal(query_set.query(7), features[tuples[7]])


@pytest.mark.parametrize("query,k", [("rank", 3), ("strict", 4)])
def test_simulate_asks_k_option_queries(query, k, capsys):
    code = main(
        [
            "simulate",
            "--features",
            "examples/synthetic.npz",
            "--choice",
            query,
            "--k",
            str(k),
            "--tuples",
            "300",
            "--max-queries",
            "2",
            "--samples",
            "20",
            "--quiet",
        ]
    )
    assert code == 0
    assert f"asked 2 {query} queries" in capsys.readouterr().out


def test_tuples_of_a_large_trajectory_set_stay_small_in_memory():
    drawn = trajectory_tuples(1_000_000, 3, n_tuples=2000, rng=0)
    assert drawn.shape == (2000, 3) and len(np.unique(drawn, axis=0)) == 2000
    assert np.all(np.diff(drawn, axis=1) > 0)
