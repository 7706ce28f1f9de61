import itertools

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dempref.core.acquisition import (
    ACQUISITIONS,
    disagreement,
    get_acquisition,
    max_regret,
    maxmin_volume_removal,
    prepare_disagreement,
    prepare_thompson,
    regret,
    thompson,
)
from dempref.core.belief import BeliefSamples
from dempref.core.choice import Strict, Weak
from dempref.core.objective import Objective
from dempref.core.search import select_query
from dempref.errors import InputError
from dempref.queries.sets import QuerySet

finite = st.floats(-3, 3, allow_nan=False, allow_infinity=False)
NEW = ["maxmin", "disagreement", "regret", "max-regret", "thompson"]


def unit(w):
    return w / np.linalg.norm(w, axis=1, keepdims=True)


SHARP = Strict(beta=5.0)


def values(name, weights, queries, choice=SHARP, rng=0):
    samples = BeliefSamples(np.asarray(weights, dtype=float))
    objective = Objective(samples, choice, get_acquisition(name), rng=np.random.default_rng(rng))
    return objective.values(np.asarray(queries, dtype=float))


def literal_disagreement(p, w):
    m = len(w)
    out = np.zeros(p.shape[1])
    for q in range(p.shape[1]):
        for a in range(m):
            for b in range(m):
                dist = np.sum((w[a] - w[b]) ** 2)
                out[q] += dist * 0.5 * np.sum((p[a, q] - p[b, q]) ** 2)
    return out / m**2


def literal_regrets(w, f):
    """Expected and maximum symmetric regret over sample pairs, by loops."""
    r = np.einsum("md,nkd->mnk", unit(w), f)
    best = r.argmax(axis=2)
    mean, worst = np.zeros(len(f)), np.zeros(len(f))
    for q in range(len(f)):
        pairs = list(itertools.product(range(len(w)), repeat=2))
        mean[q] = np.mean([r[a, q, best[a, q]] - r[a, q, best[b, q]] for a, b in pairs])
        for a, b in pairs:
            i, j = best[a, q], best[b, q]
            if i != j:
                worst[q] = max(worst[q], r[a, q, i] - r[a, q, j] + r[b, q, j] - r[b, q, i])
    return mean, worst


def test_every_new_acquisition_is_registered_with_a_cited_docstring():
    functions = {
        "maxmin": maxmin_volume_removal,
        "disagreement": disagreement,
        "regret": regret,
        "max-regret": max_regret,
        "thompson": thompson,
    }
    for name in NEW:
        acquisition = ACQUISITIONS[name]
        assert acquisition.name == name
        assert not acquisition.supports_stopping
        assert any(year in functions[name].__doc__ for year in ("2017", "2019", "2020"))
    assert not ACQUISITIONS["regret"].needs_probabilities
    assert ACQUISITIONS["disagreement"].needs_probabilities


# ----- small cases whose best query is known by hand -------------------------------------------
def test_maxmin_prefers_the_balanced_query_and_shares_theorem_1():
    w = np.array([[1.0, 0.0]] * 5 + [[0.0, 1.0]] * 5)
    balanced = [[3.0, 0.0], [0.0, 3.0]]  # each half of the samples picks another option
    agreed = [[3.0, 3.0], [0.0, 0.0]]  # every sample picks option 0: an answer removes nothing
    trivial = [[1.0, 1.0], [1.0, 1.0]]
    v = values("maxmin", w, [balanced, agreed, trivial])
    assert v[0] == pytest.approx(0.5, abs=1e-6)
    assert v[1] < 1e-6
    # The trivial query is a global maximum (1 - 1/K) for strict queries, as for volume
    # removal (Theorem 1): the max-min form does not fix that flaw.
    assert v[2] == pytest.approx(0.5, abs=1e-12)


def test_disagreement_asks_what_separates_far_apart_hypotheses_and_ignores_trivial_queries():
    w = np.array([[0.9, 0.0]] * 4 + [[-0.9, 0.0]] * 4)
    separating = [[3.0, 0.0], [-3.0, 0.0]]
    same_for_all = [[0.0, 3.0], [0.0, -3.0]]
    trivial = [[1.0, 1.0], [1.0, 1.0]]
    v = values("disagreement", w, [separating, same_for_all, trivial])
    assert v.argmax() == 0
    assert v[2] == pytest.approx(0.0, abs=1e-12)
    # Far-apart hypotheses count more: the same split between closer samples is worth less.
    close = np.array([[0.9, 0.5]] * 4 + [[-0.9, 0.5]] * 4) * 0.3
    assert values("disagreement", close, [separating])[0] < v[0]


@given(
    arrays(np.float64, (5, 3), elements=finite),
    arrays(np.float64, (4, 2, 3), elements=finite),
    st.sampled_from([Strict(beta=2.0), Weak(beta=1.0, delta=0.5)]),
)
def test_disagreement_matches_the_literal_double_sum(w, f, model):
    p = np.exp(model.log_probs(w, f))
    got = disagreement(p, None, f, prepare_disagreement(BeliefSamples(w), None))
    np.testing.assert_allclose(got, literal_disagreement(p, w), atol=1e-9)
    assert np.all(got >= 0)


def test_regret_prefers_the_query_that_hypotheses_disagree_on_by_most_reward():
    w = np.array([[1.0, 0.0], [0.0, 1.0]])
    disputed = [[1.0, 0.0], [0.0, 1.0]]  # each sample prefers another option, regret 1
    agreed = [[1.0, 1.0], [0.0, 0.0]]  # both prefer option 0
    mild = [[0.2, 0.0], [0.0, 0.2]]
    v = values("regret", w, [disputed, agreed, mild])
    np.testing.assert_allclose(v, [0.5, 0.0, 0.1], atol=1e-12)
    worst = values("max-regret", w, [disputed, agreed, mild])
    np.testing.assert_allclose(worst, [2.0, 0.0, 0.4], atol=1e-12)


@given(
    arrays(np.float64, (6, 3), elements=finite.filter(lambda x: abs(x) > 1e-3)),
    st.integers(2, 3),
    st.integers(0, 10_000),
)
def test_regrets_match_their_pairwise_definitions(w, k, seed):
    f = np.random.default_rng(seed).normal(size=(5, k, 3))
    mean, worst = literal_regrets(w, f)
    context = unit(w)
    np.testing.assert_allclose(regret(None, None, f, context), mean, atol=1e-9)
    np.testing.assert_allclose(max_regret(None, None, f, context), worst, atol=1e-9)


def test_thompson_asks_the_optimal_trajectories_of_its_draws():
    features = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.6, 0.6]])
    query_set = QuerySet.from_features(features)
    samples = BeliefSamples(np.array([[1.0, 0.0], [0.0, 1.0]]))
    acquisition = get_acquisition("thompson")
    selection = select_query(query_set, Objective(samples, Strict(), acquisition, rng=0))
    assert set(query_set.options(selection.index)) == {1, 2}
    context = prepare_thompson(samples, np.random.default_rng(0))
    assert sorted(map(tuple, context)) == [(0.0, 1.0), (1.0, 0.0)]


# ----- the extended protocol -------------------------------------------------------------------
class NoProbabilities:
    name = "strict"

    def check_options(self, n_options):
        pass

    def log_probs(self, *args, **kwargs):
        raise AssertionError("log_probs must not be called when needs_probabilities is false")


@pytest.mark.parametrize("name", ["regret", "max-regret", "thompson"])
def test_search_skips_probabilities_when_not_needed(name):
    rng = np.random.default_rng(0)
    query_set = QuerySet.from_features(rng.normal(size=(12, 3)))
    samples = BeliefSamples(unit(rng.normal(size=(10, 3))))
    select_query(query_set, Objective(samples, NoProbabilities(), get_acquisition(name), rng=0))


@pytest.mark.parametrize("name", NEW)
def test_selection_does_not_depend_on_chunks_or_threads(name):
    rng = np.random.default_rng(1)
    query_set = QuerySet.from_features(rng.normal(size=(40, 3)))
    samples = BeliefSamples(unit(rng.normal(size=(20, 3))) * 0.8)
    acquisition = get_acquisition(name)
    picks = {
        select_query(
            query_set, Objective(samples, Strict(), acquisition, rng=7), chunk_size=c, n_threads=t
        ).index
        for c, t in [(1024, 1), (7, 1), (7, 2), (50, 2)]
    }
    assert len(picks) == 1


def test_the_objective_draws_the_context_once_and_refuses_the_random_baseline():
    samples = BeliefSamples(np.eye(2))
    objective = Objective(samples, Strict(), get_acquisition("thompson"), rng=3)
    expected = prepare_thompson(samples, np.random.default_rng(3))
    np.testing.assert_array_equal(objective.context, expected)
    with pytest.raises(InputError, match="Random selection is a strategy of its own"):
        Objective(samples, Strict(), "random")


def test_thompson_needs_k_samples():
    with pytest.raises(InputError, match="at least K = 3 belief samples"):
        thompson(None, None, np.ones((1, 3, 2)), np.ones((2, 2)))
