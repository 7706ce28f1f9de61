"""The reward protocol: the linear and the GP reward behind one seam, and a registered
third reward that the learner takes without an edit."""

from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np
import pytest

from dempref.core.belief import Belief
from dempref.core.choice import Strict, Weak
from dempref.errors import InputError
from dempref.learner import Learner, make_learner
from dempref.learner_spec import LearnerSpec
from dempref.queries.sets import QuerySet
from dempref.rewards import REWARDS, as_reward, reward_class
from dempref.rewards.base import NORMALIZER_SEED, BoundReward, Reward, make_belief
from dempref.rewards.gp import GPReward
from dempref.rewards.gp.belief import GaussianBelief
from dempref.rewards.linear import BoundLinearReward, LinearReward


def _query_set(seed=0, n=60, d=3):
    rng = np.random.default_rng(seed)
    return QuerySet.from_features(rng.normal(size=(n, d)), rng=seed)


def _conditioning(query_set):
    demonstrations = query_set.trajectory_features[:2]
    answers = [(query_set.query(i), i % 3) for i in range(4)]  # weak: 0, 1 or About Equal
    return demonstrations, answers


def test_both_rewards_implement_the_protocol_and_resolve_by_name():
    query_set = _query_set()
    for name, reward in (("linear", LinearReward()), ("gp", GPReward(n_features=20))):
        assert isinstance(reward, Reward) and reward_class(name) is type(reward)
        bound = reward.bind(query_set)
        assert isinstance(bound, BoundReward) and bound.spec is reward
        z = bound.map(query_set.trajectory_features)
        assert z.shape == (len(query_set.trajectory_features), bound.d)
    assert list(REWARDS)[:2] == ["linear", "gp"]
    assert LinearReward.linear_in_features and not GPReward.linear_in_features
    with pytest.raises(InputError, match="one of 'linear', 'gp'"):
        reward_class("neural")


def test_the_linear_belief_is_the_hand_built_one():
    query_set = _query_set()
    demonstrations, answers = _conditioning(query_set)
    choice = Weak(1.0, 0.5)
    built = make_belief(
        LinearReward().bind(query_set),
        choice,
        demonstrations=demonstrations,
        answers=answers,
        demo_likelihood="normalized",
        beta_demo=2.0,
    )
    by_hand = Belief(
        3,
        choice,
        beta_demo=2.0,
        demo_likelihood="normalized",
        demo_normalizer=query_set.reference_trajectories(1_000, rng=NORMALIZER_SEED),
    ).with_demonstrations(demonstrations)
    for query, answer in answers:
        by_hand = by_hand.with_answer(query, answer)
    weights = np.random.default_rng(1).normal(size=(50, 3)) * 0.5
    assert built.n_answers == 4 and len(built.demonstrations) == 2
    np.testing.assert_array_equal(built.log_likelihood(weights), by_hand.log_likelihood(weights))
    # Not a trivial agreement: the answers move the likelihood.
    assert not np.allclose(built.log_likelihood(weights), make_belief(
        LinearReward().bind(query_set), choice, demonstrations=demonstrations,
        demo_likelihood="normalized", beta_demo=2.0,
    ).log_likelihood(weights))  # fmt: skip


def test_the_gp_belief_is_the_hand_built_one_on_z_features():
    query_set = _query_set()
    demonstrations, answers = _conditioning(query_set)
    bound = GPReward(n_features=20).bind(query_set)
    choice = Weak(1.0, 0.5)
    built = make_belief(bound, choice, demonstrations=demonstrations, answers=answers)
    z = bound.features
    by_hand = GaussianBelief(
        20, choice, demo_normalizer=z(query_set.reference_trajectories(1_000, rng=0))
    ).with_demonstrations(z(demonstrations))
    for query, answer in answers:
        by_hand = by_hand.with_answer(z(query), answer)
    state = np.random.default_rng(2).normal(size=(30, 21))  # v and a learned beta_D's u
    np.testing.assert_array_equal(built.log_posterior(state), by_hand.log_posterior(state))


def test_none_is_a_deprecated_spelling_of_the_linear_reward():
    query_set = _query_set()
    with pytest.warns(DeprecationWarning) as caught:
        old = Learner(query_set, Weak(), reward=None, rng=4)  # the deprecated keyword form
    messages = [str(w.message) for w in caught]
    assert any("`reward=None`" in m for m in messages)
    assert any("Learner.from_spec" in m for m in messages)  # the keyword form's own
    new = Learner.from_spec(LearnerSpec(reward="linear"), query_set, rng=4)
    assert isinstance(old.reward, BoundLinearReward)
    np.testing.assert_array_equal(old.samples.weights, new.samples.weights)
    with pytest.raises(TypeError, match="must be a reward model"):
        as_reward(3)


@dataclass(frozen=True)
class Halved(LinearReward):
    """A toy reward: the linear reward on half the features, ``w . Phi / 2``, which only
    a constant cost may price."""

    name: ClassVar[str] = "halved"
    title: ClassVar[str] = "the halved reward"
    linear_in_features: ClassVar[bool] = False
    costs: ClassVar[tuple[str, ...]] = ("constant",)

    def bind(self, source):
        return BoundHalved(self, replace(source, features=source.features / 2))


@dataclass(frozen=True, eq=False)
class BoundHalved(BoundLinearReward):
    def map(self, features):
        return np.asarray(features) / 2

    def linear_weights(self, samples, trajectories=None):
        return np.asarray(getattr(samples, "weights", samples)) / 2


@pytest.fixture
def halved():
    REWARDS.register("halved", Halved)
    yield
    REWARDS.unregister("halved")


def test_a_registered_reward_is_learned_through_the_spec_without_an_edit(halved):
    query_set = _query_set(seed=5)
    user = np.array([0.6, -0.8, 0.0])

    def person(query):  # a deterministic strict user
        return int(np.argmax(query @ user))

    # Half the features under beta = 2 are the features under beta = 1 (exactly: halving
    # is exact in binary), so the toy learner is the linear learner, query for query.
    toy = make_learner(LearnerSpec(reward="halved", choice="strict", beta=2.0, n_samples=40),
                       query_set, 9)  # fmt: skip
    linear = make_learner(LearnerSpec(choice="strict", beta=1.0, n_samples=40), query_set, 9)
    assert isinstance(toy.reward, BoundHalved) and isinstance(toy.choice, Strict)
    toy_run = toy.run(person, max_queries=4, true_weights=user)
    linear_run = linear.run(person, max_queries=4, true_weights=user)
    assert [r.index for r in toy_run.records] == [r.index for r in linear_run.records]
    assert toy_run.alignments == linear_run.alignments
    np.testing.assert_array_equal(toy.linear_weights(), linear.samples.weights / 2)
    # The spec's rules follow from the toy's declared capabilities.
    with pytest.raises(InputError, match="use cost_kind='constant'"):
        LearnerSpec(reward="halved", cost=0.1, cost_kind="interpretability")
