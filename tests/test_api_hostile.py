"""Hostile calls to the library: each one that used to fail deep inside (AttributeError,
NumPy's "need at least one array to concatenate", float32 overflow, a silent truncation)
raises a ValueError or TypeError of dempref's InputError family that names the argument
and says what was expected."""

import warnings

import numpy as np
import pytest

from dempref.core.belief import SamplerSettings
from dempref.core.choice import Strict, Weak
from dempref.errors import InputError, InputTypeError
from dempref.learner import Learner, make_learner
from dempref.learner_spec import LearnerSpec
from dempref.queries.sets import QuerySet
from dempref.users import SimulatedUser

FEATURES = np.random.default_rng(0).normal(size=(12, 4))
SAMPLER = SamplerSettings(n_samples=20, burn_in=20, thin=1, n_chains=4)
SPEC = LearnerSpec(n_samples=20, burn_in=20, thin=1, n_chains=4)  # SAMPLER's settings


@pytest.fixture
def query_set():
    return QuerySet.from_features(FEATURES)


@pytest.fixture
def learner(query_set):
    return Learner.from_spec(SPEC, query_set, rng=0)


CONSTRUCTION = {
    "query set an ndarray": (
        lambda qs: Learner.from_spec(SPEC, FEATURES),
        InputTypeError,
        ["`query_set`", "QuerySet.from_features"],
    ),
    "query set None": (lambda qs: Learner.from_spec(SPEC, None), InputTypeError, ["`query_set`"]),
    # the deprecated keyword form still refuses what is no choice model or sampler
    "choice None": (lambda qs: Learner(qs, None), InputTypeError, ["`choice`", "Weak()"]),
    "choice 'weak'": (
        lambda qs: Learner(qs, "weak"),
        InputTypeError,
        ["`choice`", "make_choice_model('weak')"],
    ),
    "sampler 'x'": (
        lambda qs: Learner(qs, Weak(), sampler="x"),
        InputTypeError,
        ["`sampler`", "SamplerSettings"],
    ),
    "Learner.from_spec(dict)": (
        lambda qs: Learner.from_spec({"choice": "weak"}, qs),
        InputTypeError,
        ["`spec`", "LearnerSpec.from_json"],
    ),
    "make_learner(dict)": (
        lambda qs: make_learner({"choice": "weak"}, qs),
        InputTypeError,
        ["`spec`", "LearnerSpec.from_json"],
    ),
    "Weak(beta='1')": (lambda qs: Weak(beta="1"), InputTypeError, ["`beta`", "number"]),
    "Strict(beta=3.5e38)": (lambda qs: Strict(beta=3.5e38), InputError, ["`beta`", "1e+06"]),
    "Weak(beta=1e39)": (lambda qs: Weak(beta=1e39), InputError, ["`beta`", "overflows"]),
    "Weak(beta=1e300)": (lambda qs: Weak(beta=1e300), InputError, ["`beta`", "certain"]),
    "Weak(delta=1e300)": (lambda qs: Weak(delta=1e300), InputError, ["`delta`", "1e+06"]),
    "spec beta 1e39": (lambda qs: LearnerSpec(beta=1e39), InputError, ["`beta`", "1e+06"]),
    "spec beta_demo 1e300": (
        lambda qs: LearnerSpec(beta_demo=1e300),
        InputError,
        ["`beta_demo`", "1e+06"],
    ),
    "3-feature user on 4 features": (
        lambda qs: SimulatedUser(np.ones(3), Weak(), rng=0)(qs.query(0)),
        InputError,
        ["d = 3 true weights", "(K, 3)", "(2, 4)"],
    ),
    "user weights too large": (
        lambda qs: SimulatedUser(np.full(4, 1e308), Weak(), rng=0),
        InputError,
        ["`true_weights`", "scale them"],
    ),
}


@pytest.mark.parametrize("case", sorted(CONSTRUCTION))
def test_a_wrong_argument_is_named_when_it_is_given(query_set, case):
    call, error, words = CONSTRUCTION[case]
    with pytest.raises(error) as raised, warnings.catch_warnings():
        # (some cases are the deprecated keyword form of the learner, which warns)
        warnings.filterwarnings("ignore", r"Learner\(query_set", DeprecationWarning)
        call(query_set)
    assert isinstance(raised.value, ValueError)  # the InputError family
    for word in words:
        assert word in str(raised.value), str(raised.value)


@pytest.mark.parametrize("index", [1.5, True, 2.9, float("nan"), "3", np.float64(2.0), None])
def test_update_refuses_an_index_that_is_not_an_integer(learner, index):
    """1.5 and 2.9 were truncated (the same query could be recorded twice)."""
    with pytest.raises(InputTypeError, match="`index` must be an integer index in 0 .. "):
        learner.update(index, 0)
    assert learner.n_asked == 0 and learner.belief.n_answers == 0


@pytest.mark.parametrize("index", [-1, 66, 10**30])
def test_update_refuses_an_index_outside_the_set(learner, index):
    with pytest.raises(InputError, match=f"in 0 .. {learner.query_set.n_queries - 1}; got"):
        learner.update(index, 0)


def test_update_with_an_integer_index_still_learns(learner):
    learner.update(np.int64(3), 1)
    learner.update(4, 0)
    assert learner.belief.n_answers == 2 and learner.excluded == [3, 4]


@pytest.mark.parametrize("returned", [None, "1", 1.5, True, [0]])
def test_a_user_callable_that_returns_no_integer_is_named(learner, returned):
    with pytest.raises(InputTypeError, match="the `user` callable must return the answer"):
        learner.run(lambda query: returned, max_queries=1)


def test_a_user_callable_returning_an_integral_float_is_taken(learner):
    history = learner.run(lambda query: 1.0, max_queries=2)
    assert [r.answer for r in history.records] == [1, 1]


def test_a_user_answer_out_of_range_names_the_answer(learner):
    with pytest.raises(InputError, match="answer 7 is out of range"):
        learner.run(lambda query: 7, max_queries=1)


def test_the_largest_rationality_still_computes_finite_probabilities(query_set):
    """At the bound, everything stays finite: the bound refuses nothing that works."""
    from dempref.util._checks import MAX_RATIONALITY

    for model in (
        {"choice": "strict", "beta": MAX_RATIONALITY},
        {"choice": "weak", "beta": MAX_RATIONALITY, "delta": MAX_RATIONALITY},
    ):
        learner = Learner.from_spec(SPEC.replace(**model), query_set, rng=1)
        selection = learner.select()
        assert np.isfinite(selection.value)
        learner.update(selection.index, 0)
        assert np.all(np.isfinite(learner.samples.weights))
