"""Partial dependence of a learned reward, with a band over samples."""

import numpy as np
import pytest

from dempref.errors import InputError
from dempref.rewards.gp.partial_dependence import partial_dependence


def additive_samples(shift):
    """Rewards of samples m: (1 + m / 10) sin(x0) + x1^2 + shift_m (an unidentified level)."""

    def reward_samples(features):
        scale = 1 + np.arange(5)[:, None] / 10
        return scale * np.sin(features[:, 0]) + features[:, 1] ** 2 + shift[:, None]

    return reward_samples


@pytest.mark.parametrize("method", ["median", "average"])
def test_one_feature_of_an_additive_reward_gives_its_centred_shape(method):
    rng = np.random.default_rng(0)
    trajectories = rng.normal(size=(300, 3))
    pd = partial_dependence(
        additive_samples(rng.normal(size=5) * 10), trajectories, 0, grid_size=15, method=method
    )
    grid = pd.grid[0]
    assert grid.shape == (15,) and pd.mean.shape == pd.lower.shape == (15,)
    np.testing.assert_allclose(grid[[0, -1]], np.percentile(trajectories[:, 0], [2, 98]))
    expected = np.sin(grid) - np.sin(grid).mean()
    np.testing.assert_allclose(pd.mean, expected * 1.2, atol=1e-9)  # mean scale of 1 .. 1.4
    # The random levels of the samples are gone: the band is only the shape's spread.
    np.testing.assert_allclose(pd.samples[0], expected, atol=1e-9)
    assert np.all(pd.lower <= pd.mean + 1e-12) and np.all(pd.mean <= pd.upper + 1e-12)


def test_two_features_give_a_surface():
    trajectories = np.random.default_rng(1).normal(size=(100, 3))
    pd = partial_dependence(additive_samples(np.zeros(5)), trajectories, (0, 1), grid_size=6)
    assert pd.mean.shape == (6, 6) and pd.samples.shape == (5, 6, 6)
    g0, g1 = pd.grid
    surface = 1.2 * np.sin(g0)[:, None] + (g1**2)[None, :]
    np.testing.assert_allclose(pd.mean, surface - surface.mean(), atol=1e-9)


def test_bad_arguments_are_named():
    trajectories = np.zeros((10, 2))
    reward = additive_samples(np.zeros(5))
    with pytest.raises(InputError, match="out of range"):
        partial_dependence(reward, trajectories, 2)
    with pytest.raises(InputError, match="one or two"):
        partial_dependence(reward, trajectories, (0, 0))
    with pytest.raises(InputError, match="method"):
        partial_dependence(reward, trajectories, 0, method="mean")
