"""Ground-truth rewards of simulated users beyond ``w . Phi``, for the nonlinear experiment.

Each truth is a function of a domain's trajectory features ``Phi`` ``(N, d) -> (N,)``,
drawn for one user from that user's random generator (so every learner of a run
teaches the same user), and scaled so that its standard deviation over the
domain's trajectories equals that of a typical linear user of the domain (the
median over random unit weights): answers are then about as informative as on the
linear control, whatever the truth's shape.

- ``bowl`` (LDS): a quadratic bowl around a target state,
  ``-||(Phi - Phi_target) / s||^2`` with the target the features of a random
  trajectory of the set and ``s`` the features' standard deviations.
- ``speed-band`` (Driver): a preferred band of the speed feature (flat inside,
  falling quadratically outside; centre and width random), plus a small linear
  term on the other features so that trajectories inside the band are still ordered.
- ``collision`` (Driver): a penalty that grows exponentially as the robot comes
  close to the other car (the collision feature above a random threshold), plus a
  small linear term on the other features.
- ``gp-draw`` (synthetic): a random draw of the GP learner's own prior (RBF kernel,
  median lengthscale) through 2,000 random features of a separate seed, so the
  learner's 200 features differ from the truth's.
- ``linear`` (any domain): ``w* . Phi`` with ``w*`` uniform on the unit sphere, the
  control; it carries its weights, so alignment can be measured.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dempref.errors import InputError
from dempref.rewards.gp.features import MEDIAN, RandomFeatures
from dempref.util.seeding import unit_sphere

LINEAR_SHARE = 0.3
"""Weight of the linear term beside a nonlinear one (before scaling)."""

COLLISION_SHARPNESS = 2.0
"""Growth rate of the collision penalty per standard deviation of the collision feature."""


@dataclass(frozen=True, eq=False)
class Truth:
    """A simulated user's true reward.

    Attributes:
        name: the truth's kind.
        reward: ``(N, d) -> (N,)`` true rewards of trajectory features.
        weights: ``(d,)`` for the linear control, else ``None``.
    """

    name: str
    reward: Callable[[np.ndarray], np.ndarray]
    weights: np.ndarray | None = None

    def __call__(self, features: np.ndarray) -> np.ndarray:
        return self.reward(np.asarray(features, dtype=np.float64))


LINEAR_TRUTH = "linear"
"""The truth that is linear in the features (a weight vector), which every reward can learn."""

TRUTHS = ("bowl", "speed-band", "collision", "gp-draw", LINEAR_TRUTH)
"""The truths, by name."""

DOMAIN_TRUTHS = {
    "lds": ("bowl", "linear"),
    "driver": ("speed-band", "collision", "linear"),
    "synthetic": ("gp-draw", "linear"),
}
"""The truths taught in each domain of the experiment."""


def make_truth(
    name: str, trajectories: np.ndarray, rng: np.random.Generator, *, names: tuple[str, ...] = ()
) -> Truth:
    """Truth ``name`` for one user, drawn with ``rng`` and scaled on ``trajectories`` ``(N, d)``.

    ``names``: the feature names (``speed`` and ``collision`` for the Driver truths).
    """
    d = trajectories.shape[1]
    if name == LINEAR_TRUTH:
        weights = unit_sphere(1, d, rng=rng)[0]
        return Truth(name, lambda phi: phi @ weights, weights)
    raw = _raw_truth(name, trajectories, rng, names)
    target = typical_linear_spread(trajectories)
    spread = float(np.std(raw(trajectories)))
    if not spread > 0:
        raise InputError(f"truth {name!r} is constant on the trajectory set.")
    return Truth(name, lambda phi: raw(phi) * (target / spread))


def typical_linear_spread(trajectories: np.ndarray, n: int = 200) -> float:
    """Median, over ``n`` fixed random unit weights, of the std of ``w . Phi`` on the set."""
    weights = unit_sphere(n, trajectories.shape[1], rng=0)
    return float(np.median(np.std(trajectories @ weights.T, axis=0)))


def _raw_truth(
    name: str, trajectories: np.ndarray, rng: np.random.Generator, names: tuple[str, ...]
) -> Callable[[np.ndarray], np.ndarray]:
    mean, std = trajectories.mean(axis=0), trajectories.std(axis=0)
    std = np.where(std > 0, std, 1.0)
    d = trajectories.shape[1]
    if name == "bowl":
        target = trajectories[rng.integers(len(trajectories))]
        return lambda phi: -(((phi - target) / std) ** 2).sum(axis=1)
    if name in ("speed-band", "collision"):
        key = "speed" if name == "speed-band" else "collision"
        if key not in names:
            raise InputError(f"truth {name!r} needs a feature named {key!r}; got {names}.")
        i = names.index(key)
        others = [j for j in range(d) if j != i]
        linear = np.zeros(d)
        linear[others] = unit_sphere(1, len(others), rng=rng)[0] * LINEAR_SHARE / std[others]
        if name == "speed-band":
            low, high = np.sort(rng.uniform(*np.percentile(trajectories[:, i], [15, 85]), 2))

            def shape(phi: np.ndarray) -> np.ndarray:
                outside = np.maximum(0.0, low - phi[:, i]) + np.maximum(0.0, phi[:, i] - high)
                return -((outside / std[i]) ** 2)

        else:
            threshold = np.percentile(trajectories[:, i], rng.uniform(40, 80))

            def shape(phi: np.ndarray) -> np.ndarray:
                return -np.exp(COLLISION_SHARPNESS * (phi[:, i] - threshold) / std[i])

        return lambda phi: shape(phi) + (phi - mean) @ linear
    if name == "gp-draw":
        features = RandomFeatures.fit(
            trajectories, lengthscale=MEDIAN, n_features=2_000, rng=int(rng.integers(2**31))
        )
        weights = rng.standard_normal(features.n_features)
        return lambda phi: features(phi) @ weights
    raise InputError(f"unknown truth {name!r}; expected one of {TRUTHS}.")
