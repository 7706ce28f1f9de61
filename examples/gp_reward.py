"""Learn a reward that is not linear in the features: a Gaussian-process reward from one
demonstration and 15 weak answers of a person whose reward is a bowl, beside the linear
reward taught the same way.

    python examples/gp_reward.py
"""

import numpy as np

from dempref import Learner, LearnerSpec, QuerySet, RewardUser, kendall_tau

features = np.random.default_rng(0).normal(size=(100, 4))  # Φ of 100 trajectories
query_set = QuerySet.from_features(features)


def true_reward(phi: np.ndarray) -> np.ndarray:  # what the person wants: a bowl, not linear
    return -((phi[:, 0] - 0.5) ** 2) - (phi[:, 1] + 0.3) ** 2


best = features[[np.argmax(true_reward(features))]]  # one demonstration
for name, reward in (("GP", {"reward": "gp", "gp_features": 100}), ("linear", {})):
    spec = LearnerSpec(choice="weak", beta=5.0, delta=1.0, **reward)
    learner = Learner.from_spec(spec, query_set, rng=0, demonstrations=best)
    learner.run(RewardUser(true_reward, learner.choice, rng=1), max_queries=15)
    rewards = learner.reward_samples(features)  # (M, N): each trajectory's reward per sample
    tau = kendall_tau(rewards.mean(axis=0), true_reward(features))
    print(f"Kendall tau of the {name} reward against the true one: {tau:.2f}")
