"""The fused kernels against the NumPy reference (the fallback without numba: test_search)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dempref.core.acquisition import get_acquisition
from dempref.core.belief import BeliefSamples
from dempref.core.choice import Ranking, Strict, Weak
from dempref.core.kernels import COVERED, MAX_DELTA, fused_scorer, numba_available
from dempref.core.objective import Objective
from dempref.core.search import RESCORE_TOLERANCE, select_query
from dempref.core.stopping import ConstantCost, InterpretabilityCost
from dempref.errors import InputError
from dempref.queries.sets import QuerySet

pytestmark = pytest.mark.skipif(not numba_available(), reason="numba is not installed")

# The scan's float32 error must stay well inside the rescoring margin (1e-4) for
# the search to return the float64 argmax. Measured: below 1e-6 on ordinary sets,
# 3e-6 with beta * R in the thousands (float32 rounding of the reward gap itself).
SCAN_TOLERANCE = 1e-5
MODELS = {"strict": Strict, "weak": Weak}


def make_model(name, beta, delta):
    return Strict(beta=beta) if name == "strict" else Weak(beta=beta, delta=delta)


def reference(query_set, samples, model, acquisition):
    """NumPy float64 values of every query: the search's reference path."""
    features = query_set.take(np.arange(query_set.n_queries))
    return Objective(samples, model, get_acquisition(acquisition)).values(features)


def check_against_reference(query_set, samples, model, acquisition):
    scorer = fused_scorer(query_set, samples, model, get_acquisition(acquisition), kernel="numba")
    expected = reference(query_set, samples, model, acquisition)
    scanned = scorer.scan(0, query_set.n_queries)
    assert scanned.dtype == np.float32 and np.all(np.isfinite(scanned))
    np.testing.assert_allclose(scanned, expected, rtol=0, atol=SCAN_TOLERANCE)
    exact = scorer.exact(np.arange(query_set.n_queries))
    np.testing.assert_allclose(exact, expected, rtol=0, atol=1e-12)
    for kernel in ("numba", "numpy"):
        chosen = select_query(
            query_set, Objective(samples, model, get_acquisition(acquisition)), kernel=kernel
        )
        assert chosen.index == int(np.argmax(expected)), kernel
        assert chosen.value == pytest.approx(expected.max(), abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    pair=st.sampled_from(COVERED),
    d=st.integers(1, 7),
    n_samples=st.integers(1, 120),
    n_queries=st.integers(1, 700),
    beta=st.floats(0, 20),
    delta=st.floats(0, 6),
    from_features=st.booleans(),
)
def test_kernel_matches_the_numpy_reference_on_random_sets(
    seed, pair, d, n_samples, n_queries, beta, delta, from_features
):
    rng = np.random.default_rng(seed)
    if from_features:
        query_set = QuerySet.from_features(rng.normal(size=(40, d)), max_pairs=n_queries, rng=seed)
    else:
        query_set = QuerySet.from_queries(rng.normal(size=(n_queries, 2, d)))
    weights = rng.normal(size=(n_samples, d))
    samples = BeliefSamples(weights / np.maximum(1, np.linalg.norm(weights, axis=1))[:, None])
    model_name, acquisition = pair
    check_against_reference(query_set, samples, make_model(model_name, beta, delta), acquisition)


def adversarial_set(rng, d=4, n=600):
    """Ordinary queries mixed with identical options, huge reward gaps and near-ties."""
    queries = rng.normal(size=(n, 2, d))
    queries[::7, 1] = queries[::7, 0]  # identical options
    queries[1::7] *= 1e3  # |beta * (R_1 - R_0)| in the thousands
    queries[2::7, 1] = queries[2::7, 0] + 1e-7  # almost identical
    queries[3::7] = queries[3]  # exact duplicates: ties go to the lowest index
    return QuerySet.from_queries(queries)


@pytest.mark.parametrize("pair", COVERED)
@pytest.mark.parametrize(
    ("beta", "delta"),
    [(1.0, 0.0), (1e4, 1.0), (1e6, 0.0), (0.0, 1.0), (3.0, 1e-6), (2.0, 30.0)],
    ids=["delta0", "beta1e4", "beta1e6-delta0", "beta0", "delta-tiny", "delta30"],
)
def test_kernel_matches_the_reference_on_adversarial_sets(pair, beta, delta):
    rng = np.random.default_rng(7)
    query_set = adversarial_set(rng)
    samples = BeliefSamples(rng.normal(size=(100, 4)) * 0.5)
    model_name, acquisition = pair
    check_against_reference(query_set, samples, make_model(model_name, beta, delta), acquisition)


@pytest.mark.parametrize("pair", COVERED)
def test_identical_options_teach_nothing(pair):
    rng = np.random.default_rng(3)
    option = rng.normal(size=(50, 1, 3))
    query_set = QuerySet.from_queries(np.concatenate([option, option], axis=1))
    samples = BeliefSamples(rng.normal(size=(64, 3)) * 0.5)
    model_name, acquisition = pair
    model = make_model(model_name, 2.0, 0.5)
    values = fused_scorer(query_set, samples, model, get_acquisition(acquisition)).scan(0, 50)
    if acquisition == "information":
        np.testing.assert_allclose(values, 0, atol=1e-6)
    else:  # every sample answers alike: the volume removed is that of one answer distribution
        expected = reference(query_set, samples, model, acquisition)
        np.testing.assert_allclose(values, expected, atol=SCAN_TOLERANCE)


@pytest.mark.parametrize("acquisition", ["information", "volume"])
def test_learned_beta_and_delta_per_sample(acquisition):
    rng = np.random.default_rng(11)
    query_set = QuerySet.from_queries(rng.normal(size=(400, 2, 3)))
    samples = BeliefSamples(
        rng.normal(size=(50, 3)) * 0.5,
        delta=rng.uniform(0, 5, 50),
        beta=rng.uniform(0, 10, 50),
    )
    check_against_reference(query_set, samples, Weak(), acquisition)
    check_against_reference(
        query_set, BeliefSamples(samples.weights, beta=samples.beta), Strict(), acquisition
    )


def test_many_near_ties_of_strict_volume_removal_still_give_the_float64_argmax():
    # Strict volume removal peaks at 1/2 for every query with p = 1/2 (Theorem 1):
    # thousands of finalists within the float32 margin, narrowed by the float64 kernel.
    rng = np.random.default_rng(5)
    queries = rng.normal(size=(20_000, 2, 4))
    queries[:, 1] = queries[:, 0] + 1e-3 * rng.normal(size=(20_000, 4))
    query_set = QuerySet.from_queries(queries)
    samples = BeliefSamples(rng.normal(size=(100, 4)) * 0.5)
    expected = reference(query_set, samples, Strict(), "volume")
    assert np.sum(expected >= expected.max() - RESCORE_TOLERANCE) > 1000
    chosen = select_query(
        query_set, Objective(samples, Strict(), get_acquisition("volume")), kernel="numba"
    )
    assert chosen.index == int(np.argmax(expected))


@pytest.mark.parametrize("cost", [ConstantCost(0.3), InterpretabilityCost(0.5)])
@pytest.mark.parametrize("pair", COVERED)
def test_costs_and_exclusions_on_the_kernel_path(cost, pair):
    rng = np.random.default_rng(2)
    query_set = QuerySet.from_features(rng.normal(size=(60, 3)))
    samples = BeliefSamples(rng.normal(size=(40, 3)) * 0.5)
    model = make_model(pair[0], 1.5, 0.8)
    acquisition = get_acquisition(pair[1])
    features = query_set.take(np.arange(query_set.n_queries))
    objective = Objective(samples, model, acquisition, cost)(features)
    best = int(np.argmax(objective))
    objective[best] = -np.inf
    runner_up = int(np.argmax(objective))
    chosen = select_query(
        query_set, Objective(samples, model, acquisition, cost), exclude=[best], kernel="numba"
    )
    assert chosen.index == runner_up
    assert chosen.objective == pytest.approx(objective[runner_up], abs=1e-12)


def test_cases_without_a_kernel_fall_back_or_say_why():
    rng = np.random.default_rng(4)
    triples = QuerySet.from_queries(rng.normal(size=(30, 3, 2)))
    samples = BeliefSamples(rng.normal(size=(20, 2)) * 0.5)
    information = get_acquisition("information")
    assert fused_scorer(triples, samples, Ranking(), information) is None
    with pytest.raises(InputError, match="no fused kernel for 'information' with 'rank'"):
        fused_scorer(triples, samples, Ranking(), information, kernel="numba")
    with pytest.raises(InputError, match="K = 3"):
        fused_scorer(triples, samples, Strict(), information, kernel="numba")
    pairs = QuerySet.from_queries(rng.normal(size=(30, 2, 2)))
    far = Weak(delta=MAX_DELTA + 1)
    assert fused_scorer(pairs, samples, far, information) is None
    # The NumPy path still chooses, and the same query as the brute force.
    expected = reference(pairs, samples, far, "information")
    assert select_query(pairs, Objective(samples, far, information)).index == int(
        np.argmax(expected)
    )
    with pytest.raises(InputError, match="kernel"):
        select_query(pairs, Objective(samples, Weak(), information), kernel="fortran")


WARM_UP_CHECK = """
import json
import numpy as np
from dempref.core import kernels
from dempref.core.acquisition import get_acquisition
from dempref.core.belief import BeliefSamples
from dempref.core.choice import Strict, Weak
from dempref.core.objective import Objective
from dempref.queries.sets import QuerySet
from dempref.core.search import select_query

NAMES = ("strict_pair_scores", "strict_pair_scores_exact", "weak_pair_scores",
         "weak_pair_scores_exact")
assert kernels.warm_up()
module = kernels._numba_kernels()
warmed = {name: len(getattr(module, name).signatures) for name in NAMES}
rng = np.random.default_rng(0)
samples = BeliefSamples(rng.standard_normal((50, 3)))
sets = [
    QuerySet.from_features(rng.standard_normal((40, 3)), max_pairs=500, rng=1),
    QuerySet.from_queries(rng.standard_normal((300, 2, 3))),
]
for query_set in sets:
    for choice in (Strict(), Weak()):
        for acquisition in ("information", "volume"):
            select_query(query_set, Objective(samples, choice, get_acquisition(acquisition)))
after = {name: len(getattr(module, name).signatures) for name in NAMES}
print(json.dumps([warmed, after]))
"""


def test_warm_up_loads_every_kernel_a_search_then_uses():
    # In a fresh process: the searches after the warm-up compile or load nothing more.
    import json
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-c", WARM_UP_CHECK], capture_output=True, text=True, check=True
    )
    warmed, after = json.loads(out.stdout.strip().splitlines()[-1])
    assert all(count >= 1 for count in warmed.values()), warmed
    assert after == warmed
