import numpy as np
import pytest

from dempref.cli import main
from dempref.core.acquisition import get_acquisition
from dempref.core.belief import Belief, SamplerSettings
from dempref.core.choice import Strict
from dempref.core.objective import Objective
from dempref.core.search import select_query
from dempref.errors import InputError
from dempref.learner import Learner
from dempref.learner_spec import LearnerSpec
from dempref.queries.batch import (
    BATCH_METHODS,
    query_distances,
    random_candidates,
    select_batch,
    successive_elimination,
    top_candidates,
)
from dempref.queries.sets import QuerySet
from dempref.queries.tuples import tuple_query_set
from dempref.users import SimulatedUser


@pytest.fixture(scope="module")
def problem():
    rng = np.random.default_rng(0)
    query_set = QuerySet.from_features(rng.normal(size=(60, 4)))  # 1770 pairs
    belief = Belief(4, Strict())
    w_true = np.array([0.7, -0.5, 0.5, 0.1])
    user = SimulatedUser(w_true, Strict(), rng=1)
    for index in rng.choice(query_set.n_queries, 4, replace=False):
        belief = belief.with_answer(query_set.query(index), user(query_set.query(index)))
    samples = belief.sample(SamplerSettings(n_samples=100, n_chains=20), rng=2)
    return query_set, samples


def mean_pairwise_distance(query_set, selections):
    d = query_distances(query_set.take([s.index for s in selections]))
    return d[np.triu_indices(len(d), 1)].mean()


@pytest.mark.parametrize("method", sorted(BATCH_METHODS))
def test_every_method_returns_b_distinct_queries(problem, method):
    query_set, samples = problem
    batch = select_batch(
        query_set,
        Objective(samples, Strict(), get_acquisition("information")),
        batch_size=6,
        method=method,
    )
    indices = [s.index for s in batch]
    assert len(indices) == 6 == len(set(indices))
    objectives = [s.objective for s in batch]
    assert objectives == sorted(objectives, reverse=True)


def test_greedy_batch_starts_with_the_single_best_query(problem):
    query_set, samples = problem
    acquisition = get_acquisition("information")
    best = select_query(query_set, Objective(samples, Strict(), acquisition))
    batch = select_batch(query_set, Objective(samples, Strict(), acquisition), batch_size=3)
    assert batch[0].index == best.index


@pytest.mark.parametrize("method", ["dpp", "medoids", "successive-elimination"])
def test_diverse_methods_spread_out_more_than_greedy(problem, method):
    query_set, samples = problem
    acquisition = get_acquisition("information")
    greedy = select_batch(query_set, Objective(samples, Strict(), acquisition), batch_size=5)
    diverse = select_batch(
        query_set, Objective(samples, Strict(), acquisition), batch_size=5, method=method
    )
    assert mean_pairwise_distance(query_set, diverse) > mean_pairwise_distance(query_set, greedy)


def test_query_distances_ignore_the_order_of_the_options():
    rng = np.random.default_rng(3)
    f = rng.normal(size=(5, 3, 2))
    d = query_distances(f)
    swapped = query_distances(f[:, [2, 0, 1]])
    np.testing.assert_allclose(d, swapped, atol=1e-12)
    np.testing.assert_allclose(d, d.T)
    assert np.all(np.diag(d) == 0)
    pair = np.array([[[1.0, 0.0], [0.0, 0.0]], [[0.0, 0.0], [1.0, 0.0]]])
    assert query_distances(pair)[0, 1] == pytest.approx(0.0)  # the same question
    with pytest.raises(InputError, match=r"shape \(B, K, d\)"):
        query_distances(np.ones((3, 2)))


def test_successive_elimination_drops_the_weaker_of_the_closest_pair():
    distances = np.array([[0.0, 0.1, 5.0], [0.1, 0.0, 5.0], [5.0, 5.0, 0.0]])
    kept = successive_elimination(distances, np.array([1.0, 2.0, 0.5]), 2)
    np.testing.assert_array_equal(kept, [1, 2])


def test_boundary_medoids_need_two_options():
    features = np.random.default_rng(0).normal(size=(12, 2))
    query_set, _ = tuple_query_set(features, 3, n_tuples=100)
    samples = Belief(2, Strict()).sample(SamplerSettings(n_samples=20, n_chains=5), rng=0)
    with pytest.raises(InputError, match="boundary medoids need two-option queries"):
        select_batch(
            query_set,
            Objective(samples, Strict(), get_acquisition("information")),
            batch_size=3,
            method="boundary-medoids",
        )


def test_batch_arguments_are_checked(problem):
    query_set, samples = problem
    acquisition = get_acquisition("volume")
    with pytest.raises(InputError, match="`reduced_size` \\(2\\) must be at least `batch_size`"):
        select_batch(
            query_set, Objective(samples, Strict(), acquisition), batch_size=3, reduced_size=2
        )
    with pytest.raises(InputError, match="`batch_method` must be one of"):
        select_batch(
            query_set, Objective(samples, Strict(), acquisition), batch_size=3, method="kmeans"
        )


def test_top_candidates_respects_exclusions_and_random_picks(problem):
    query_set, samples = problem
    info = get_acquisition("information")
    index, values, _ = top_candidates(query_set, Objective(samples, Strict(), info), 5)
    assert np.all(np.diff(values) <= 0)
    again, _, _ = top_candidates(
        query_set, Objective(samples, Strict(), info), 5, exclude=index[:2]
    )
    np.testing.assert_array_equal(again[:3], index[2:])
    picks, _, _ = random_candidates(query_set, 5, rng=0)
    assert len(set(picks.tolist())) == 5


def test_learner_asks_a_batch_then_updates_once():
    rng = np.random.default_rng(4)
    query_set = QuerySet.from_features(rng.normal(size=(30, 3)))
    spec = LearnerSpec(choice="strict", n_samples=20, n_chains=5)
    learner = Learner.from_spec(spec, query_set, rng=0)
    user = SimulatedUser(np.array([1.0, 0.0, 0.0]), Strict(), rng=1)
    history = learner.run(
        user, max_queries=7, true_weights=user.weights, batch_size=3, batch_method="dpp"
    )
    assert [r.number for r in history.records] == list(range(1, 8))
    alignments = [r.alignment for r in history.records]
    assert alignments[0] == alignments[1] == alignments[2] != alignments[3]
    assert learner.belief.n_answers == 7 and learner.n_asked == 7
    assert len({r.index for r in history.records[:3]}) == 3


def test_simulate_with_batches(capsys):
    code = main(
        [
            "simulate",
            "--features",
            "examples/synthetic.npz",
            "--max-queries",
            "4",
            "--samples",
            "20",
            "--batch-size",
            "2",
            "--batch-method",
            "medoids",
            "--quiet",
        ]
    )
    assert code == 0
    assert "asked 4 weak queries" in capsys.readouterr().out
