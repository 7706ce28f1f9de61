"""The GP reward through the learner's one seam: LearnerSpec(reward="gp", ...)."""

import numpy as np
import pytest

from dempref.core.choice import Weak
from dempref.core.metrics import fitted_alignment, kendall_tau
from dempref.errors import InputError
from dempref.learner import Learner
from dempref.learner_spec import LearnerSpec
from dempref.queries.sets import QuerySet
from dempref.rewards.gp import GaussianBelief, GPReward
from dempref.users import RewardUser


def one_d_set(n=100, seed=0):
    x = np.sort(np.random.default_rng(seed).uniform(-2, 2, size=(n, 1)), axis=0)
    return x, QuerySet.from_features(x)


def truth(features):
    return 1.5 * np.sin(2.5 * features[:, 0])  # three turns over [-2, 2]


def teach(reward, n_queries=25, seed=0):
    x, query_set = one_d_set()
    spec = LearnerSpec(choice="weak", beta=5.0, delta=1.0, **reward)
    learner = Learner.from_spec(spec, query_set, rng=seed)
    learner.run(RewardUser(truth, learner.choice, rng=seed + 1), max_queries=n_queries)
    return kendall_tau(learner.reward_samples(x).mean(axis=0), truth(x))


def test_the_gp_learner_recovers_a_one_dimensional_nonlinear_function():
    gp = teach({"reward": "gp", "gp_lengthscale": 0.5})
    linear = teach(
        {"reward": "linear"}
    )  # a linear reward of one feature is monotone: it cannot follow sin
    assert gp > 0.8
    assert gp > linear + 0.5


def test_same_seed_same_queries_and_samples():
    x, query_set = one_d_set()

    def run():
        spec = LearnerSpec(reward="gp", gp_features=50, beta=5.0)
        learner = Learner.from_spec(spec, query_set, rng=4)
        history = learner.run(RewardUser(truth, learner.choice, rng=1), max_queries=3)
        return [r.index for r in history.records], learner.samples.weights

    (first_queries, first_samples), (second_queries, second_samples) = run(), run()
    assert first_queries == second_queries
    np.testing.assert_array_equal(first_samples, second_samples)


def test_demonstrations_answers_and_rewards_are_given_in_phi():
    x, query_set = one_d_set()
    best = x[[np.argmax(truth(x))]]
    spec = LearnerSpec(reward="gp", gp_features=60, beta=5.0)
    learner = Learner.from_spec(spec, query_set, rng=0, demonstrations=best)
    assert isinstance(learner.belief, GaussianBelief)
    assert learner.belief.demonstrations.shape == (1, 60)
    assert learner.belief.demo_normalizer.shape == (100, 60)  # z of the set's trajectories
    assert learner.samples.weights.shape == (100, 60)
    selection = learner.select()
    learner.update(selection.index, 0)
    np.testing.assert_allclose(
        learner.belief.queries[0], learner.reward.map(query_set.query(selection.index))
    )
    assert learner.reward_samples(x).shape == (100, 100)
    # The demonstration is the best trajectory: the learned reward already rates it highly.
    mean = learner.reward_samples(x).mean(axis=0)
    assert mean[np.argmax(truth(x))] > np.percentile(mean, 75)


def test_what_a_gp_reward_refuses():
    x, query_set = one_d_set()
    with pytest.raises(InputError, match="likelihood over a trajectory set"):
        LearnerSpec(reward="gp", demo_likelihood="paper")
    with pytest.raises(InputError, match="likelihood over a trajectory set"):
        GaussianBelief(2, Weak(), demo_likelihood="paper")
    with pytest.raises(InputError, match="even"):
        GPReward(n_features=21)
    with pytest.raises(InputError, match="lengthscale"):
        GPReward(lengthscale="short")


def test_the_alignment_of_a_gp_reward_is_that_of_its_linear_fits():
    x, query_set = one_d_set()
    learner = Learner.from_spec(
        LearnerSpec(reward="gp", gp_features=40, beta=5.0), query_set, rng=0
    )
    history = learner.run(lambda q: int(q[1, 0] > q[0, 0]), max_queries=3, true_weights=[1.0])
    fits = learner.linear_weights()
    assert fits.shape == (100, 1)
    assert history.alignments[-1] == fitted_alignment([1.0], learner.reward_samples(x), x)
    assert learner.estimate() == pytest.approx(np.sign(fits.mean(axis=0)))


def test_batches_of_queries_with_a_gp_reward():
    _, query_set = one_d_set(40)
    learner = Learner.from_spec(LearnerSpec(reward="gp", gp_features=40), query_set, rng=0)
    for method in ("greedy", "medoids", "dpp", "successive-elimination"):
        batch = learner.select_batch(3, method)
        assert len({s.index for s in batch}) == 3
    learner.update_batch([s.index for s in batch], [0, 1, 2])
    assert learner.belief.n_answers == 3 and learner.belief.queries.shape == (3, 2, 40)
    with pytest.raises(InputError, match="convex hull"):
        learner.select_batch(3, "boundary-medoids")
