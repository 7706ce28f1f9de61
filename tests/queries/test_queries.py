import zipfile

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dempref.errors import InputError
from dempref.queries.sets import QuerySet, _pair_from_index, trajectory_pairs


@given(st.integers(2, 60))
def test_linear_pair_index_maps_to_every_pair_in_order(n):
    k = np.arange(n * (n - 1) // 2)
    i, j = np.triu_indices(n, k=1)
    np.testing.assert_array_equal(_pair_from_index(k, n), np.stack([i, j], axis=1))


def test_random_subset_of_pairs_is_distinct_valid_and_seeded():
    pairs = trajectory_pairs(100_000, max_pairs=5000, rng=3)
    assert pairs.shape == (5000, 2)
    assert np.all(pairs[:, 0] < pairs[:, 1]) and pairs.max() < 100_000
    assert len({tuple(p) for p in pairs}) == 5000
    np.testing.assert_array_equal(pairs, trajectory_pairs(100_000, max_pairs=5000, rng=3))
    assert not np.array_equal(pairs, trajectory_pairs(100_000, max_pairs=5000, rng=4))


@given(st.integers(3, 40), st.floats(0.0, 1.0), st.integers(0, 1000))
def test_a_subset_of_any_size_is_distinct_sorted_and_valid(n, fraction, seed):
    total = n * (n - 1) // 2
    size = max(1, min(total - 1, round(fraction * total)))  # up to all pairs but one
    pairs = trajectory_pairs(n, max_pairs=size, rng=seed)
    assert pairs.shape == (size, 2)
    assert np.all(pairs[:, 0] < pairs[:, 1]) and pairs.min() >= 0 and pairs.max() < n
    keys = pairs[:, 0] * n + pairs[:, 1]
    assert np.all(np.diff(keys) > 0)  # distinct and sorted


@pytest.mark.parametrize("size", [3, 8])  # fewer than half the pairs, and most of them
def test_each_pair_is_kept_with_the_same_probability(size):
    # 6 trajectories have 15 pairs; over 3,000 seeds each pair is kept size/15 of the time.
    counts = np.zeros((6, 6))
    for seed in range(3000):
        pairs = trajectory_pairs(6, max_pairs=size, rng=seed)
        counts[pairs[:, 0], pairs[:, 1]] += 1
    frequencies = counts[np.triu_indices(6, k=1)] / 3000
    p = size / 15
    assert np.all(np.abs(frequencies - p) < 4 * np.sqrt(p * (1 - p) / 3000))


def test_all_pairs_when_few_and_chunks(tmp_path):
    features = np.arange(10.0).reshape(5, 2)
    qs = QuerySet.from_features(features, names=["a", "b"])
    assert qs.n_queries == 10 and qs.n_options == 2 and qs.d == 2
    np.testing.assert_array_equal(qs.query(0), features[[0, 1]])
    np.testing.assert_array_equal(qs.chunk(2, 5), features[qs.pairs[2:5]])
    assert qs.chunk(0, 3, np.float32).dtype == np.float32
    assert qs.options(9) == (3, 4)


@pytest.mark.parametrize("compress", [False, True])
@pytest.mark.parametrize("kind", ["features", "queries"])
def test_save_and_load_round_trip(tmp_path, kind, compress):
    rng = np.random.default_rng(0)
    if kind == "features":
        qs = QuerySet.from_features(
            rng.normal(size=(20, 3)),
            params=rng.normal(size=(20, 5)),
            names=["x", "y", "z"],
            metadata={"domain": "toy"},
        )
    else:
        qs = QuerySet.from_queries(rng.normal(size=(7, 3, 3)), params=rng.normal(size=(7, 3, 2)))
    path = qs.save(tmp_path / "set.npz", compress=compress)
    with zipfile.ZipFile(path) as archive:
        methods = {info.compress_type for info in archive.infolist()}
    assert methods == {zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED}
    back = QuerySet.load(path)
    np.testing.assert_array_equal(back.features, qs.features)
    assert back.n_queries == qs.n_queries and back.n_options == qs.n_options
    np.testing.assert_array_equal(back.params, qs.params)
    assert back.names == qs.names and back.metadata == qs.metadata


def test_loading_bad_files_gives_clear_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        QuerySet.load(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_text("not an archive")
    with pytest.raises(InputError, match="not an .npz archive"):
        QuerySet.load(tmp_path / "junk.npz")
    np.savez(tmp_path / "nokeys.npz", other=np.zeros(3))
    with pytest.raises(InputError, match="exactly one of the arrays 'queries'"):
        QuerySet.load(tmp_path / "nokeys.npz")
    np.savez(tmp_path / "both.npz", queries=np.zeros((2, 2, 3)), features=np.zeros((4, 3)))
    with pytest.raises(InputError, match="exactly one"):
        QuerySet.load(tmp_path / "both.npz")
    bad = np.ones((4, 3))
    bad[2, 1] = np.inf
    np.savez(tmp_path / "inf.npz", features=bad)
    with pytest.raises(InputError, match="NaN or infinite"):
        QuerySet.load(tmp_path / "inf.npz")
    np.savez(tmp_path / "shape.npz", queries=np.zeros((4, 3)))
    with pytest.raises(InputError, match=r"3-D array of shape \(n_queries, K, d\); got shape"):
        QuerySet.load(tmp_path / "shape.npz")


def test_bad_sets_give_clear_errors():
    with pytest.raises(InputError, match="empty"):
        QuerySet.from_features(np.zeros((0, 3)))
    with pytest.raises(InputError, match="at least 2 trajectories"):
        QuerySet.from_features(np.zeros((1, 3)))
    with pytest.raises(InputError, match="K >= 2"):
        QuerySet.from_queries(np.zeros((3, 1, 2)))
    with pytest.raises(InputError, match="names"):
        QuerySet.from_features(np.zeros((3, 2)), names=["a"])
    with pytest.raises(InputError, match="pairs"):
        QuerySet.from_features(np.zeros((3, 2)), pairs=[[0, 5]])
    with pytest.raises(InputError, match="numeric"):
        QuerySet.from_features([["a", "b"], ["c", "d"]])
