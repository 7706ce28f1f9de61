"""One simulated run from one seed, as ``dempref simulate`` runs it: a simulated person
with true weights answers weak questions chosen by information gain.

    python examples/simulate.py
"""

import numpy as np

from dempref import LearnerSpec, QuerySet, SimulationConfig, simulate

query_set = QuerySet.from_features(np.random.default_rng(0).normal(size=(200, 4)))
config = SimulationConfig(
    learner=LearnerSpec(choice="weak", n_samples=50),
    n_queries=10,
    true_weights=(0.5, -0.5, 0.5, 0.5),
)
result = simulate(query_set, config, seed=0)  # the same seed gives the same run
print(f"alignment after {result.queries_asked} queries: {result.alignment[-1]:.2f}")
print("About Equal answers:", result.about_equal)
