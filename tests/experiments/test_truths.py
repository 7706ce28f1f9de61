"""The nonlinear ground truths: their shapes, their scale and their seeds."""

import numpy as np
import pytest

from dempref.domains import make
from dempref.errors import InputError
from dempref.experiments.truths import DOMAIN_TRUTHS, make_truth, typical_linear_spread


@pytest.fixture(scope="module")
def sets():
    out = {"synthetic": (np.random.default_rng(0).normal(size=(2000, 4)), ("x1", "x2", "x3", "x4"))}
    for name in ("lds", "driver"):
        env = make(name)
        out[name] = (env.batch_features(env.sample_params(2000, rng=0)), env.feature_names)
    return out


def test_every_truth_has_the_spread_of_a_typical_linear_user_and_its_own_seed(sets):
    for domain, truths in DOMAIN_TRUTHS.items():
        trajectories, names = sets[domain]
        for name in truths:
            a = make_truth(name, trajectories, np.random.default_rng(1), names=names)
            b = make_truth(name, trajectories, np.random.default_rng(1), names=names)
            c = make_truth(name, trajectories, np.random.default_rng(2), names=names)
            values = a(trajectories)
            assert values.shape == (2000,) and np.isfinite(values).all()
            np.testing.assert_array_equal(values, b(trajectories))
            assert not np.allclose(values, c(trajectories))
            if name != "linear":
                assert np.std(values) == pytest.approx(typical_linear_spread(trajectories))
            else:
                np.testing.assert_allclose(values, trajectories @ a.weights)


def test_the_shapes_are_what_they_say(sets):
    lds, lds_names = sets["lds"]
    bowl = make_truth("bowl", lds, np.random.default_rng(3))
    best = lds[np.argmax(bowl(lds))]
    assert bowl(best[None])[0] == pytest.approx(0.0)  # the target is a trajectory of the set
    driver, names = sets["driver"]
    speed = names.index("speed")
    band = make_truth("speed-band", driver, np.random.default_rng(4), names=names)
    base = np.tile(np.median(driver, axis=0), (200, 1))
    base[:, speed] = np.linspace(driver[:, speed].min(), driver[:, speed].max(), 200)
    values = band(base)
    peak = np.flatnonzero(np.isclose(values, values.max()))
    assert len(peak) > 10  # flat inside the band
    assert np.all(np.diff(values[: peak[0] + 1]) >= -1e-12)  # rising into it
    assert np.all(np.diff(values[peak[-1] :]) <= 1e-12)  # falling out of it
    collision = names.index("collision")
    penalty = make_truth("collision", driver, np.random.default_rng(5), names=names)
    base[:, collision] = np.linspace(driver[:, collision].min(), driver[:, collision].max(), 200)
    base[:, speed] = np.median(driver[:, speed])
    drops = -np.diff(penalty(base))
    assert np.all(drops > 0) and drops[-1] > 20 * drops[0]  # ever steeper near the other car


def test_a_truth_that_needs_a_feature_says_so(sets):
    trajectories, _ = sets["synthetic"]
    with pytest.raises(InputError, match="'speed'"):
        make_truth("speed-band", trajectories, np.random.default_rng(0), names=("a", "b", "c", "d"))
    with pytest.raises(InputError, match="unknown truth"):
        make_truth("cubic", trajectories, np.random.default_rng(0))
