"""A learner from its specification, the form the command line, the experiments and the app
use: JSON in, JSON out, every setting checked when the specification is made.

    python examples/learner_spec.py
"""

import numpy as np

from dempref import InputError, LearnerSpec, QuerySet, make_learner

query_set = QuerySet.from_features(np.random.default_rng(0).normal(size=(200, 4)))
spec = LearnerSpec(choice="weak", beta=1.0, acquisition="information", cost=0.2)
learner = make_learner(spec, query_set, rng=0)
same = LearnerSpec.from_json(spec.to_json())  # what a session stores
faster = spec.replace(n_samples=50)  # a variant of an experiment
assert same == spec and faster.n_samples == 50
print("spec round-trips through JSON:", same == spec)

try:
    LearnerSpec(choice="weak", beta=-1.0)
except InputError as error:  # the message names the setting and the fix
    print("refused:", error)
