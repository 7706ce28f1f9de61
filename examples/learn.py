"""Teach a learner the weights of a simulated person in 20 answers (the README's tour).

python examples/learn.py
"""

import numpy as np

from dempref import Learner, LearnerSpec, QuerySet, SimulatedUser

features = np.random.default_rng(0).normal(size=(200, 4))  # Φ of 200 trajectories
query_set = QuerySet.from_features(features)  # all 19,900 pairs are candidates
spec = LearnerSpec(choice="weak", beta=1.0, delta=1.0)  # the person may say "About Equal"
learner = Learner.from_spec(spec, query_set, rng=0)  # asks by information gain

user = SimulatedUser(np.array([0.5, -0.5, 0.5, 0.5]), learner.choice, rng=1)
history = learner.run(user, max_queries=20, true_weights=user.weights)
print(f"alignment after {len(history.alignments) - 1} answers: {history.alignments[-1]:.2f}")
print("estimated direction:", np.round(learner.samples.mean_direction(), 2))
