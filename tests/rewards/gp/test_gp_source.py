"""The query set in z-space: the same choice as materializing z, chunk by chunk."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dempref.core.acquisition import get_acquisition
from dempref.core.belief import BeliefSamples
from dempref.core.choice import Strict, Weak
from dempref.core.objective import Objective
from dempref.core.search import select_query, select_random
from dempref.core.stopping import ConstantCost, InterpretabilityCost
from dempref.errors import InputError
from dempref.queries.sets import QuerySet
from dempref.rewards.gp.features import RandomFeatures
from dempref.rewards.gp.source import FeatureMappedQueries


def mapped(kind, seed, n_features=40, cache_bytes=None):
    rng = np.random.default_rng(seed)
    if kind == "pairs":
        source = QuerySet.from_features(rng.normal(size=(60, 3)))
    else:
        source = QuerySet.from_queries(rng.normal(size=(1500, 2, 3)))
    z = RandomFeatures.fit(source.trajectory_features, n_features=n_features, rng=seed)
    options = {} if cache_bytes is None else {"cache_bytes": cache_bytes}
    return source, z, FeatureMappedQueries(source, z, **options)


@settings(max_examples=20)
@given(
    seed=st.integers(0, 10_000),
    kind=st.sampled_from(["pairs", "queries"]),
    cached=st.booleans(),
    choice=st.sampled_from([Strict(beta=3.0), Weak(beta=3.0, delta=0.5)]),
    acquisition=st.sampled_from(["information", "volume", "disagreement"]),
)
def test_the_adapter_chooses_the_query_that_materialized_z_features_choose(
    seed, kind, cached, choice, acquisition
):
    source, z, queries = mapped(kind, seed, cache_bytes=None if cached else 0)
    materialized = QuerySet.from_queries(z(source.take(np.arange(source.n_queries))))
    samples = BeliefSamples(np.random.default_rng(seed).normal(size=(30, z.n_features)))
    acquisition_ = get_acquisition(acquisition)
    exclude = [0, 5, 7]
    objective = Objective(samples, choice, acquisition_, rng=1)
    ours = queries.select(objective, exclude=exclude, n_threads=2)
    reference = select_query(materialized, objective, exclude=exclude, n_threads=1)
    assert ours.index == reference.index
    assert ours.value == pytest.approx(reference.value, rel=1e-9, abs=1e-12)
    np.testing.assert_allclose(queries.query(ours.index), materialized.query(ours.index))
    assert queries.options(ours.index) == source.options(ours.index)


def test_chunks_are_z_of_the_wrapped_chunks_in_float32_and_float64():
    for kind in ("pairs", "queries"):
        source, z, queries = mapped(kind, 0)
        assert (queries.n_queries, queries.n_options, queries.d) == (
            source.n_queries,
            2,
            z.n_features,
        )
        for dtype in (np.float32, np.float64):
            chunk = queries.chunk(10, 50, dtype)
            assert chunk.dtype == dtype and chunk.shape == (40, 2, z.n_features)
            np.testing.assert_allclose(chunk, z(source.chunk(10, 50)), atol=2e-6)
        np.testing.assert_allclose(queries.take([3, 1]), z(source.take([3, 1])))
        reference = queries.reference_trajectories(25, rng=0)
        np.testing.assert_allclose(reference, z(source.reference_trajectories(25, rng=0)))


def test_a_trajectory_set_too_big_for_the_cache_is_mapped_per_chunk():
    _, _, small = mapped("pairs", 0, cache_bytes=0)
    assert small._trajectory_z is None
    _, _, kept = mapped("pairs", 0)
    assert kept._trajectory_z is not None and kept._trajectory_z.shape == (60, 40)


def test_query_dependent_costs_and_continuous_sources_are_refused():
    _, z, queries = mapped("pairs", 0)
    samples = BeliefSamples(np.zeros((4, z.n_features)))
    information = get_acquisition("information")
    with pytest.raises(InputError, match="constant query cost"):
        queries.select(Objective(samples, Weak(), information, InterpretabilityCost(0.1)))
    with pytest.raises(InputError, match="constant query cost"):
        queries.select_random(InterpretabilityCost(0.1), rng=0)
    queries.select(Objective(samples, Weak(), information, ConstantCost(0.1)))
    with pytest.raises(InputError, match="discrete query set"):
        FeatureMappedQueries(object(), z)
    with pytest.raises(InputError, match="d = 3"):
        FeatureMappedQueries(QuerySet.from_features(np.zeros((5, 2))), z)


def test_a_random_pick_is_the_wrapped_sets_draw():
    source, _, queries = mapped("pairs", 3)
    ours = queries.select_random(ConstantCost(0.5), exclude=[1, 2], rng=7)
    reference = select_random(source, cost=ConstantCost(0.5), exclude=[1, 2], rng=7)
    assert ours == reference
