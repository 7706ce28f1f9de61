"""Any Gymnasium environment with a continuous action space becomes a domain: give it a
feature function of the observations ``(T + 1, obs_dim)`` and actions ``(T, act_dim)``.
Needs the ``[domains]`` extra.

    python examples/gym_domain.py
"""

import numpy as np

from dempref.domains.gym_adapter import GymDomain


def features(obs: np.ndarray, act: np.ndarray) -> np.ndarray:
    return np.array([obs[:, 0].mean(), (act**2).mean()])


pendulum = GymDomain(
    "Pendulum-v1", features, ("upright", "effort"), horizon=100, n_chunks=5, seed=0
)
F = pendulum.batch_features(pendulum.sample_params(100, rng=0))  # (100, 2)
print("features of 100 random tries:", F.shape)
pendulum.close()
