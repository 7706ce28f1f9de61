"""Random Fourier features against the exact kernels they approximate."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dempref.errors import InputError
from dempref.rewards.gp.features import RandomFeatures, median_distance
from dempref.rewards.gp.kernels import KERNELS, exact_kernel, kernel_of_distance


def hoeffding_bound(n_features, n_pairs, signal=1.0, failure=1e-6):
    """|z(x).z(y) - k(x, y)| over n_pairs pairs stays below this with probability 1 - failure:
    the estimate is the mean of D/2 i.i.d. cos(w . (x - y)) in [-1, 1] times sigma^2."""
    half = n_features // 2
    return signal**2 * np.sqrt(2 * np.log(2 * n_pairs / failure) / half)


@settings(max_examples=30)
@given(
    seed=st.integers(0, 10_000),
    kernel=st.sampled_from(KERNELS),
    d=st.integers(1, 6),
    lengthscale=st.floats(0.3, 3.0),
    signal=st.floats(0.2, 3.0),
    n_features=st.sampled_from([50, 200, 800]),
)
def test_the_random_feature_kernel_is_within_the_stated_error_of_the_exact_kernel(
    seed, kernel, d, lengthscale, signal, n_features
):
    rng = np.random.default_rng(seed)
    trajectories = rng.normal(size=(300, d)) * rng.uniform(0.5, 3, d) + rng.normal(size=d)
    z = RandomFeatures.fit(
        trajectories,
        kernel=kernel,
        lengthscale=lengthscale,
        signal=signal,
        n_features=n_features,
        rng=seed,
    )
    x, y = trajectories[:20], trajectories[20:45]
    approx = z(x) @ z(y).T
    exact = z.kernel_matrix(x, y)
    assert approx.shape == exact.shape == (20, 25)
    error = np.abs(approx - exact).max()
    assert error <= hoeffding_bound(n_features, approx.size, signal)
    # Every z has squared norm sigma^2: the prior variance of the reward is exact.
    np.testing.assert_allclose((z(x) ** 2).sum(axis=1), signal**2)


@pytest.mark.parametrize("kernel", KERNELS)
def test_the_error_shrinks_like_one_over_the_square_root_of_d(kernel):
    rng = np.random.default_rng(1)
    trajectories = rng.normal(size=(200, 3))
    rms = {}
    for n_features in (64, 1024):
        errors = []
        for seed in range(5):
            z = RandomFeatures.fit(
                trajectories, kernel=kernel, lengthscale=1.0, n_features=n_features, rng=seed
            )
            x = trajectories[:40]
            errors.append(z(x) @ z(x).T - z.kernel_matrix(x, x))
        rms[n_features] = np.sqrt(np.mean(np.square(errors)))
    # 16 times the features: about a quarter of the error.
    assert 2.5 < rms[64] / rms[1024] < 6.5


def test_exact_kernels_are_the_textbook_formulas():
    r = np.array([0.0, 0.5, 1.0, 2.0])
    np.testing.assert_allclose(kernel_of_distance("rbf", r), np.exp(-(r**2) / 2))
    np.testing.assert_allclose(
        kernel_of_distance("matern32", r), (1 + np.sqrt(3) * r) * np.exp(-np.sqrt(3) * r)
    )
    s = np.sqrt(5) * r
    np.testing.assert_allclose(kernel_of_distance("matern52", r), (1 + s + s**2 / 3) * np.exp(-s))
    x = np.array([[0.0, 0.0], [3.0, 4.0]])
    k = exact_kernel("rbf", x, x, lengthscale=[1.0, 2.0], signal=2.0)
    np.testing.assert_allclose(k, 4 * np.exp(-0.5 * np.array([[0, 13.0], [13.0, 0]])))


@settings(max_examples=20)
@given(seed=st.integers(0, 10_000), kernel=st.sampled_from(KERNELS))
def test_exact_kernel_matrices_are_positive_semidefinite(seed, kernel):
    x = np.random.default_rng(seed).normal(size=(30, 3))
    k = exact_kernel(kernel, x, x, lengthscale=0.7)
    assert np.linalg.eigvalsh(k).min() > -1e-8


def test_standardization_and_the_median_lengthscale():
    rng = np.random.default_rng(0)
    trajectories = rng.normal(size=(500, 2)) * [10.0, 0.1] + [5.0, -3.0]
    z = RandomFeatures.fit(trajectories, n_features=20, rng=0)
    np.testing.assert_allclose(z.mean, trajectories.mean(axis=0))
    np.testing.assert_allclose(z.scale, trajectories.std(axis=0))
    standardized = (trajectories - z.mean) / z.scale
    np.testing.assert_allclose(z.lengthscale, median_distance(standardized, rng=0))
    # Scaling a feature by a constant changes nothing after standardization.
    w = RandomFeatures.fit(trajectories * [3.0, 1.0], n_features=20, rng=0)
    np.testing.assert_allclose(w(trajectories[:5] * [3.0, 1.0]), z(trajectories[:5]), atol=1e-12)


def test_same_seed_same_features_and_float32_agrees():
    trajectories = np.random.default_rng(2).normal(size=(100, 4))
    a = RandomFeatures.fit(trajectories, kernel="matern32", rng=5)
    b = RandomFeatures.fit(trajectories, kernel="matern32", rng=5)
    np.testing.assert_array_equal(a(trajectories), b(trajectories))
    z32 = a(trajectories.reshape(50, 2, 4), np.float32)
    assert z32.dtype == np.float32 and z32.shape == (50, 2, 200)
    np.testing.assert_allclose(z32.reshape(100, -1), a(trajectories), atol=2e-6)


def test_bad_input_names_what_is_wrong():
    trajectories = np.zeros((10, 3))
    with pytest.raises(InputError, match="even"):
        RandomFeatures.fit(trajectories, n_features=201)
    with pytest.raises(InputError, match="kernel"):
        RandomFeatures.fit(trajectories, kernel="cubic")
    with pytest.raises(InputError, match="lengthscale"):
        RandomFeatures.fit(trajectories, lengthscale=[1.0, -1.0, 2.0])
    z = RandomFeatures.fit(trajectories, n_features=10)
    with pytest.raises(InputError, match="d = 3"):
        z(np.zeros((4, 2)))


@settings(max_examples=20)
@given(seed=st.integers(0, 10_000), d=st.integers(1, 5), linear=st.floats(0.1, 3.0))
def test_a_linear_part_adds_the_standardized_features_and_the_linear_kernel(seed, d, linear):
    rng = np.random.default_rng(seed)
    trajectories = rng.normal(size=(200, d)) * rng.uniform(0.5, 3, d) + rng.normal(size=d)
    plain = RandomFeatures.fit(trajectories, n_features=40, rng=seed)
    with_linear = RandomFeatures.fit(trajectories, n_features=40, linear=linear, rng=seed)
    x, y = trajectories[:7], trajectories[7:12]
    assert with_linear.n_features == 40 + d
    z = with_linear(x)
    np.testing.assert_array_equal(z[:, :40], plain(x))  # the same stationary part
    standardized = (x - trajectories.mean(axis=0)) / trajectories.std(axis=0)
    np.testing.assert_allclose(z[:, 40:], standardized * linear / np.sqrt(d), atol=1e-12)
    # Its exact kernel adds lambda^2 x^.y^ / d, which the linear features give exactly.
    added = with_linear.kernel_matrix(x, y) - plain.kernel_matrix(x, y)
    np.testing.assert_allclose(added, z[:, 40:] @ with_linear(y)[:, 40:].T, atol=1e-10)
    np.testing.assert_allclose(with_linear(x, dtype=np.float32), z, atol=1e-5)


def test_a_negative_linear_part_is_refused():
    with pytest.raises(InputError, match="`linear` must be a finite number >= 0"):
        RandomFeatures.fit(np.eye(3), linear=-1.0)
