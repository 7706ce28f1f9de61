"""The learner specification: declared constraints, JSON round trips, one constructor."""

import json
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dempref.core.belief import SamplerSettings
from dempref.core.choice import Strict, Weak, make_choice_model
from dempref.core.stopping import ConstantCost, InterpretabilityCost
from dempref.errors import InputError
from dempref.learner import Learner, make_learner
from dempref.learner_spec import CONSTRAINTS, FIELDS, LearnerSpec
from dempref.queries.sets import QuerySet
from dempref.rewards.gp import GP_SAMPLER, GPReward
from dempref.rewards.linear import LinearReward
from dempref.runs import SeedTree, demonstrations, simulated_user

specs = st.builds(
    LearnerSpec,
    choice=st.sampled_from(["strict", "weak", "rank"]),
    beta=st.floats(0, 50),
    delta=st.floats(0, 5),
    acquisition=st.sampled_from(["information", "volume", "random", "maxmin"]),
    cost=st.none() | st.floats(0, 3),
    cost_kind=st.sampled_from(["constant", "interpretability"]),
    demo_likelihood=st.sampled_from(["normalized", "paper"]),
    beta_demo=st.none() | st.floats(0, 100),
    n_samples=st.integers(1, 500),
    batch_size=st.integers(1, 5),
    exclude_asked=st.booleans(),
)


@settings(max_examples=60, deadline=None)
@given(specs)
def test_a_spec_survives_a_json_round_trip(spec):
    text = json.dumps(spec.to_json())
    assert LearnerSpec.from_json(json.loads(text)) == spec


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 2000))
def test_the_number_of_chains_is_the_largest_divisor_up_to_100(n):
    chains = LearnerSpec(n_samples=n).sampler().n_chains
    brute = [k for k in range(1, 101) if n % k == 0]
    assert chains == max(brute)


BAD = {
    "reward": "neural",
    "gp_kernel": "periodic",
    "gp_features": 201,
    "gp_lengthscale": "short",
    "gp_signal": 0.0,
    "gp_seed": -1,
    "choice": "pairwise",
    "beta": -1.0,
    "delta": float("nan"),
    "acquisition": "entropy",
    "cost": -0.5,
    "cost_kind": "linear",
    "demo_likelihood": "boltzmann",
    "beta_demo": float("inf"),
    "demo_normalizer_size": 0,
    "learn": ("gamma",),
    "n_samples": 0,
    "n_chains": 0,
    "burn_in": -1,
    "thin": 0,
    "proposal_scale": 0.0,
    "adapt": "yes",
    "exclude_asked": 1,
    "batch_size": 0,
    "batch_method": "best",
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_a_bad_value_is_refused_naming_the_field(name):
    reward = {"reward": "gp"} if name.startswith("gp_") else {}
    with pytest.raises(InputError, match=f"`{name}` must be"):
        LearnerSpec(**reward, **{name: BAD[name]})


def test_every_field_has_a_declared_constraint():
    assert set(CONSTRAINTS) == set(FIELDS)


def test_unknown_settings_are_refused():
    with pytest.raises(InputError, match="unknown learner setting.*'bogus'"):
        LearnerSpec.from_json({"choice": "weak", "bogus": 1})
    with pytest.raises(InputError, match="'query'"):
        LearnerSpec().replace(query="weak")


@pytest.mark.parametrize(
    ("changes", "fix"),
    [
        ({"choice": "strict", "learn": ("delta",)}, "use choice='weak'"),
        ({"cost": 1.0, "cost_scale": 2.0}, "cost_kind='interpretability'"),
        ({"n_samples": 100, "n_chains": 30}, "multiple of `n_chains`"),
        ({"gp_features": 100}, "set reward='gp'"),
        ({"reward": "gp", "learn": ("delta",)}, "only 'beta_demo' can be learned"),
        ({"reward": "gp", "demo_likelihood": "paper"}, "demo_likelihood='inclusive'"),
        ({"reward": "gp", "cost": 0.1, "cost_kind": "interpretability"}, "cost_kind='constant'"),
        ({"reward": "gp", "batch_method": "boundary-medoids"}, "use greedy"),
    ],
)
def test_settings_that_do_not_go_together_are_refused_with_the_fix(changes, fix):
    with pytest.raises(InputError, match=fix):
        LearnerSpec(**changes)


def test_the_spec_builds_its_choice_model_and_cost():
    assert LearnerSpec(choice="weak", beta=3.0, delta=0.4).choice_model() == Weak(3.0, 0.4)
    assert LearnerSpec(choice="strict", beta=2.0, delta=0.4).choice_model() == Strict(2.0)
    assert LearnerSpec().cost_function() is None
    assert LearnerSpec(cost=0.3).cost_function() == ConstantCost(0.3)
    cost = LearnerSpec(cost=0.3, cost_kind="interpretability").cost_function(scale=2.0)
    assert cost == InterpretabilityCost(0.3, 2.0)


def test_a_choice_model_refuses_a_parameter_it_does_not_have():
    with pytest.raises(InputError, match="no parameter 'bogus'"):
        make_choice_model("strict", bogus=1)
    with pytest.raises(InputError, match="no parameter 'delta'"):
        make_choice_model("strict", delta=1.0)


def _query_set(seed=0, n=60, d=3):
    rng = np.random.default_rng(seed)
    return QuerySet.from_features(rng.normal(size=(n, d)), rng=seed)


def test_make_learner_is_the_learner_the_spec_describes():
    query_set = _query_set()
    spec = LearnerSpec(choice="weak", beta=2.0, acquisition="volume", n_samples=40, cost=0.1)
    built = make_learner(spec, query_set, 7)
    with pytest.warns(DeprecationWarning, match="Learner.from_spec"):  # the keyword form
        by_hand = Learner(
            query_set,
            Weak(2.0, 1.0),
            acquisition="volume",
            cost=ConstantCost(0.1),
            sampler=SamplerSettings(n_samples=40, n_chains=40),
            rng=7,
        )
    np.testing.assert_array_equal(built.samples.weights, by_hand.samples.weights)
    assert built.select().index == by_hand.select().index


def test_the_reward_is_a_field_linear_by_default():
    linear = LearnerSpec(n_samples=40)
    assert linear.reward == "linear" and linear.reward_model() == LinearReward()
    assert linear.sampler() == SamplerSettings(n_samples=40, n_chains=40)  # burn-in 300, thin 10
    gp = LearnerSpec(reward="gp", gp_features=60, gp_lengthscale=0.5, gp_kernel="matern52")
    assert gp.reward_model() == GPReward(kernel="matern52", lengthscale=0.5, n_features=60)
    assert gp.sampler() == replace(GP_SAMPLER, n_samples=100, n_chains=100)
    assert gp.replace(n_samples=40, burn_in=20).sampler() == replace(
        GP_SAMPLER, n_samples=40, n_chains=40, burn_in=20
    )
    assert LearnerSpec.from_json(json.loads(json.dumps(gp.to_json()))) == gp


def test_make_learner_builds_the_gp_learner_the_spec_describes():
    query_set = _query_set()
    spec = LearnerSpec(reward="gp", gp_features=30, n_samples=20, acquisition="volume")
    built = make_learner(spec, query_set, 3)
    with pytest.warns(DeprecationWarning, match="Learner.from_spec"):  # the keyword form
        by_hand = Learner(
            query_set,
            Weak(1.0, 1.0),
            acquisition="volume",
            reward=GPReward(n_features=30),
            sampler=replace(GP_SAMPLER, n_samples=20, n_chains=20),
            rng=3,
        )
    assert built.samples.weights.shape == (20, 30)
    np.testing.assert_array_equal(built.samples.weights, by_hand.samples.weights)
    assert built.select().index == by_hand.select().index


def test_the_same_seed_tree_gives_the_same_user_and_demonstrations():
    query_set = _query_set()
    spec = LearnerSpec(choice="weak", beta=5.0)
    a = simulated_user(spec, 3, SeedTree.of_run(4), random_delta=(0.0, 2.0))
    b = simulated_user(spec, 3, SeedTree.of_run(4), random_delta=(0.0, 2.0))
    c = simulated_user(spec, 3, SeedTree.of_run(5), random_delta=(0.0, 2.0))
    np.testing.assert_array_equal(a.weights, b.weights)
    assert a.choice == b.choice and 0.0 <= a.choice.delta <= 2.0
    assert not np.array_equal(a.weights, c.weights)
    assert [a(query_set.query(i)) for i in range(20)] == [b(query_set.query(i)) for i in range(20)]
    seeds = SeedTree.of_run(4)
    first = demonstrations(a, 2, source="best-in-set", query_set=query_set, seed=seeds.user)
    rewards = query_set.trajectory_features @ a.weights
    np.testing.assert_array_equal(first @ a.weights, np.sort(rewards)[::-1][:2])


def test_a_user_with_weights_of_the_wrong_size_is_refused():
    with pytest.raises(InputError, match="d = 3"):
        simulated_user(LearnerSpec(), 3, SeedTree.of_run(0), weights=[1.0, 0.0])


def test_choice_models_declare_what_a_belief_may_learn_and_its_prior():
    from dempref.core.belief import BETA_MAX, DELTA_MAX, Belief
    from dempref.core.choice import Ranking

    assert Weak.learnable == {"delta": DELTA_MAX, "beta": BETA_MAX}
    assert Strict.learnable == Ranking.learnable == {"beta": BETA_MAX}
    assert Weak.about_equal == 2 and Strict.about_equal is None
    assert Weak().encode_answer("about_equal", 2) == 2
    assert Ranking().encode_answer([2, 0, 1], 3) == Ranking().answer_values(3).index([2, 0, 1])
    with pytest.raises(InputError, match="one of 0, 1"):
        Strict().encode_answer("about_equal", 2)
    with pytest.raises(InputError, match="delta cannot be learned with strict queries"):
        Belief(2, Strict(), learn=("delta",))
