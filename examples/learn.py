"""Teach a learner the weights of a simulated person in 20 answers (the README's tour).

python examples/learn.py
"""

import numpy as np

from dempref import Learner, QuerySet, SimulatedUser, Weak

features = np.random.default_rng(0).normal(size=(200, 4))  # Φ of 200 trajectories
query_set = QuerySet.from_features(features)  # all 19,900 pairs are candidates
choice = Weak(beta=1.0, delta=1.0)  # the person may say "About Equal"
learner = Learner(query_set, choice, acquisition="information", rng=0)

user = SimulatedUser(np.array([0.5, -0.5, 0.5, 0.5]), choice, rng=1)
history = learner.run(user, max_queries=20, true_weights=user.weights)
print(f"alignment after {len(history.alignments) - 1} answers: {history.alignments[-1]:.2f}")
print("estimated direction:", np.round(learner.samples.mean_direction(), 2))
