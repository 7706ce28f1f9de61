"""Learner.from_spec, the one constructor of a learner, and the deprecated keyword form
that a spec describes."""

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dempref.core.acquisition import ACQUISITIONS, Acquisition
from dempref.core.belief import SamplerSettings
from dempref.core.choice import Strict, Weak, model_parameters
from dempref.core.stopping import ConstantCost, InterpretabilityCost
from dempref.errors import InputError, InputTypeError
from dempref.learner import Learner, make_learner
from dempref.learner_spec import LearnerSpec
from dempref.queries.sets import QuerySet
from dempref.rewards.base import make_belief
from dempref.rewards.gp import GPReward
from dempref.util.seeding import as_generator

QUERY_SET = QuerySet.from_features(np.random.default_rng(0).normal(size=(40, 3)), rng=0)
DEMONSTRATION = QUERY_SET.trajectory_features[:1]
FAST = {"n_samples": 12, "n_chains": 4, "burn_in": 20, "thin": 2}


def _keyword_form(spec, rng, **given):
    """The learner of ``spec`` by the deprecated keyword form, each part as an object."""
    with pytest.warns(DeprecationWarning, match=r"Learner\.from_spec"):
        return Learner(
            QUERY_SET,
            spec.choice_model(),
            acquisition=spec.acquisition,
            cost=spec.cost_function(),
            beta_demo=spec.beta_demo,
            demo_likelihood=spec.demo_likelihood,
            demo_normalizer_size=spec.demo_normalizer_size,
            learn=spec.learn,
            delta_max=spec.delta_max,
            beta_max=spec.beta_max,
            beta_demo_max=spec.beta_demo_max,
            sampler=spec.sampler(),
            reward=spec.reward_model(),
            exclude_asked=spec.exclude_asked,
            batch_size=spec.batch_size,
            batch_method=spec.batch_method,
            rng=rng,
            **given,
        )


def _by_hand(spec, rng, demonstrations=None):
    """The first samples of ``spec``'s learner without the learner: the reward bound to the
    set, its belief built and sampled with the learner's generator."""
    reward = spec.reward_model().bind(QUERY_SET)
    belief = make_belief(
        reward,
        spec.choice_model(),
        demonstrations=demonstrations,
        demo_normalizer_size=spec.demo_normalizer_size,
        beta_demo=spec.beta_demo,
        demo_likelihood=spec.demo_likelihood,
        learn=spec.learn,
        delta_max=spec.delta_max,
        beta_max=spec.beta_max,
        beta_demo_max=spec.beta_demo_max,
    )
    return belief.sample(spec.sampler(), rng=as_generator(rng)).weights


linear_specs = st.builds(
    LearnerSpec,
    choice=st.sampled_from(["strict", "weak", "rank"]),
    beta=st.floats(0.1, 20),
    delta=st.floats(0, 3),
    acquisition=st.sampled_from(["information", "volume", "random"]),
    cost=st.none() | st.floats(0, 1),
    demo_likelihood=st.sampled_from(["inclusive", "normalized", "paper"]),
    beta_demo=st.none() | st.floats(0.5, 10),
    exclude_asked=st.booleans(),
    **{name: st.just(value) for name, value in FAST.items()},
)


@settings(max_examples=25, deadline=None)
@given(spec=linear_specs, seed=st.integers(0, 1000), demonstrated=st.booleans())
def test_from_spec_is_the_keyword_form_and_the_belief_by_hand_sample_for_sample(
    spec, seed, demonstrated
):
    demonstrations = DEMONSTRATION if demonstrated else None
    built = Learner.from_spec(spec, QUERY_SET, seed, demonstrations=demonstrations)
    old = _keyword_form(spec, seed, demonstrations=demonstrations)
    np.testing.assert_array_equal(built.samples.weights, old.samples.weights)
    np.testing.assert_array_equal(built.samples.weights, _by_hand(spec, seed, demonstrations))
    assert built.select().index == old.select().index
    # the keyword form is described by the same spec (a model without delta: the default)
    described = spec if "delta" in model_parameters(spec.choice) else spec.replace(delta=1.0)
    assert old.spec == described
    assert built.spec is spec


@pytest.mark.parametrize(
    "spec",
    [
        LearnerSpec(learn=("delta", "beta"), **FAST),
        LearnerSpec(choice="strict", learn=("beta",), beta_max=3.0, **FAST),
        LearnerSpec(reward="gp", gp_features=20, acquisition="volume", **FAST),
        LearnerSpec(cost=0.2, cost_kind="interpretability", cost_scale=2.0, **FAST),
    ],
    ids=["learned delta and beta", "learned beta", "gp", "interpretability cost"],
)
def test_from_spec_is_the_keyword_form_for_other_parts(spec):
    built = Learner.from_spec(spec, QUERY_SET, 5)
    old = _keyword_form(spec, 5)
    np.testing.assert_array_equal(built.samples.weights, old.samples.weights)
    np.testing.assert_array_equal(built.samples.weights, _by_hand(spec, 5))
    assert built.select().index == old.select().index
    assert old.spec == spec and old.parts.cost == built.parts.cost == spec.cost_function()


def test_make_learner_is_from_spec_by_another_name():
    spec = LearnerSpec(choice="strict", beta=2.0, **FAST)
    a = make_learner(spec, QUERY_SET, 3, cost=ConstantCost(0.5))
    b = Learner.from_spec(spec, QUERY_SET, 3, cost=ConstantCost(0.5))
    np.testing.assert_array_equal(a.samples.weights, b.samples.weights)
    assert a.cost == b.cost == ConstantCost(0.5) and a.spec.cost is None


def test_a_learned_delta_takes_the_specs_bound():
    """``delta_max`` of a spec that learns delta reaches the belief and bounds the samples."""
    spec = LearnerSpec(learn=("delta",), delta_max=0.25, **FAST)
    learner = Learner.from_spec(spec, QUERY_SET, 0)
    assert learner.belief.delta_max == 0.25 and learner.belief.prior_upper("delta") == 0.25
    deltas = learner.samples.delta
    assert deltas.max() <= 0.25 and deltas.min() >= 0
    wide = Learner.from_spec(spec.replace(delta_max=4.0), QUERY_SET, 0)
    assert wide.samples.delta.max() > 0.25  # a different bound samples differently


@pytest.mark.parametrize(
    ("given_", "words"),
    [
        ({"choice": "weak"}, ["`spec` must be a LearnerSpec", "LearnerSpec.from_json"]),
        ("weak", ["`spec` must be a LearnerSpec; got str 'weak'"]),
        (None, ["`spec` must be a LearnerSpec; got NoneType"]),
    ],
)
def test_from_spec_refuses_what_is_no_spec_with_the_hint(given_, words):
    for build in (Learner.from_spec, make_learner):
        with pytest.raises(InputTypeError) as raised:
            build(given_, QUERY_SET)
        for word in words:
            assert word in str(raised.value)


def test_the_keyword_form_refuses_what_its_spec_refuses():
    """What a spec refuses, the keyword form it describes refuses with the same message."""
    with pytest.warns(DeprecationWarning), pytest.raises(InputError, match="only 'beta_demo'"):
        Learner(QUERY_SET, Weak(), learn=("delta",), reward=GPReward(n_features=20))
    with pytest.warns(DeprecationWarning), pytest.raises(InputError, match="`batch_size` must"):
        Learner(QUERY_SET, Weak(), batch_size=0)


def test_the_keyword_form_describes_registered_objects_by_name():
    with pytest.warns(DeprecationWarning):
        learner = Learner(
            QUERY_SET,
            Strict(beta=2.0),
            acquisition=ACQUISITIONS["volume"],
            cost=InterpretabilityCost(0.1, 2.0),
            sampler=SamplerSettings(n_samples=20, n_chains=5),
            learn=("beta",),
            beta_max=np.float64(4.0),
            rng=0,
        )
    expected = LearnerSpec(
        choice="strict",
        beta=2.0,
        acquisition="volume",
        cost=0.1,
        cost_kind="interpretability",
        cost_scale=2.0,
        n_samples=20,
        n_chains=5,
        burn_in=300,
        thin=10,
        learn=("beta",),
        beta_max=4.0,
    )
    assert learner.spec == expected
    built = Learner.from_spec(expected, QUERY_SET, 0)
    np.testing.assert_array_equal(learner.samples.weights, built.samples.weights)


@pytest.mark.parametrize("bound", ["delta_max", "beta_max"])
def test_the_keyword_forms_open_bound_is_the_one_the_model_declares(bound):
    with pytest.warns(DeprecationWarning):
        learner = Learner(QUERY_SET, Weak(), learn=("delta", "beta"), rng=0)
    assert getattr(learner.spec, bound) == Weak.learnable[bound[: -len("_max")]]


class Wary(Weak):
    """A choice model that no registry knows (a subclass of a registered one)."""


def test_objects_a_spec_cannot_describe_stay_parts_of_the_keyword_form():
    ours = Acquisition("ours", lambda p, log_p: -np.sum(p * log_p, axis=-1).mean(0), False)
    choice = Wary(beta=3.0)
    reward = GPReward(n_features=20, reference_size=30)  # reference_size has no spec field
    with pytest.warns(DeprecationWarning):
        learner = Learner(QUERY_SET, choice, acquisition=ours, reward=reward, rng=0)
    assert learner.choice is choice and learner.acquisition is ours
    assert learner.reward.spec is reward and learner.samples.weights.shape == (100, 20)
    assert learner.spec.choice == "weak" and learner.spec.reward == "linear"  # not described
    assert learner.parts.sampler is None  # the bound reward's own, as before
    selection = learner.select()
    assert 0 <= selection.index < QUERY_SET.n_queries
    # the same objects through the spec's one resolution: the parts replaced
    spec = LearnerSpec(beta=3.0)
    assert replace(spec.parts(), choice=choice).choice is choice


def test_the_spec_module_does_not_import_the_learner():
    code = "import sys, dempref.learner_spec; print('dempref.learner' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
