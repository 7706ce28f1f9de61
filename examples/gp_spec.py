"""A Gaussian-process reward from the learner specification: the reward is one more field,
with the GP's settings as declared, checked fields.

    python examples/gp_spec.py
"""

import numpy as np

from dempref import InputError, LearnerSpec, QuerySet, make_learner

query_set = QuerySet.from_features(np.random.default_rng(0).normal(size=(200, 4)))
spec = LearnerSpec(reward="gp", gp_features=100, gp_lengthscale=1.5, n_samples=50)
learner = make_learner(spec, query_set, rng=0)
assert learner.samples.weights.shape == (50, 100)  # samples of v, D = 100
assert LearnerSpec.from_json(spec.to_json()) == spec
print("samples of v:", learner.samples.weights.shape)

try:
    LearnerSpec(gp_features=100)  # a GP setting without reward="gp"
except InputError as error:
    print("refused:", error)
