"""Drive the learner one question at a time, as an interface for a person does: select a
query, show its options, record the answer, and stop when the next question is not worth
its cost (Theorem 3 of the DemPref paper).

    python examples/person_in_the_loop.py

Here a rule stands in for the person; replace ``ask`` with your own interface.
"""

import numpy as np

from dempref import ABOUT_EQUAL, Learner, LearnerSpec, QuerySet

features = np.random.default_rng(0).normal(size=(100, 3))  # Φ of 100 trajectories
query_set = QuerySet.from_features(features)
learner = Learner.from_spec(LearnerSpec(choice="weak", cost=0.3), query_set, rng=0)
wanted = np.array([1.0, -0.5, 0.0])  # what the person wants, unknown to the learner


def ask(first: np.ndarray, second: np.ndarray) -> int:
    """The person's answer: 0 for the first option, 1 for the second, or About Equal."""
    gap = wanted @ (first - second)
    return ABOUT_EQUAL if abs(gap) < 0.2 else int(gap < 0)


for question in range(1, 16):
    selection = learner.select()
    if learner.should_stop(selection):
        print(f"stopped before question {question}: it would teach less than it costs")
        break
    a, b = query_set.options(selection.index)  # trajectory indices of the two options
    learner.update(selection.index, ask(features[a], features[b]))

print("estimated direction:", np.round(learner.samples.mean_direction(), 2))
