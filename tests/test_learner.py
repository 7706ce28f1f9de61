"""The learning loop end to end on a synthetic trajectory set."""

import numpy as np
import pytest

from dempref.core.choice import Strict, Weak
from dempref.errors import InputError
from dempref.learner import Learner
from dempref.learner_spec import LearnerSpec
from dempref.queries.sets import QuerySet
from dempref.simulation import SimulationConfig, simulate
from dempref.users import SimulatedUser

BETA = 5.0  # users (and learners) rational enough for the comparisons below to be clear-cut

SEEDS = range(8)
N_QUERIES = 10
# 8 users over 10 queries, 2/5 of the work of 10 users over 20. Information gain's lead is
# largest early, so the margins below keep room: on these users it leads random by 0.12 and
# volume removal by 0.07 and ends at 0.94, where volume removal ends at 0.85 and random at
# 0.78; weak queries lead strict ones by 0.04.


@pytest.fixture(scope="module")
def synthetic():
    return QuerySet.from_features(np.random.default_rng(42).normal(size=(200, 4)))


@pytest.fixture(scope="module")
def curves(synthetic):
    out = {}
    for acquisition, query in [
        ("information", "strict"),
        ("information", "weak"),
        ("volume", "strict"),
        ("random", "strict"),
    ]:
        learner = LearnerSpec(choice=query, acquisition=acquisition, beta=BETA)
        config = SimulationConfig(learner=learner, n_queries=N_QUERIES)
        out[acquisition, query] = np.array(
            [simulate(synthetic, config, seed=s).alignment for s in SEEDS]
        )
    return out


def test_information_gain_beats_random_and_volume_removal(curves):
    ig = curves["information", "strict"][:, 1:].mean()
    assert ig > curves["random", "strict"][:, 1:].mean() + 0.05
    assert ig > curves["volume", "strict"][:, 1:].mean() + 0.05
    assert curves["information", "strict"][:, -1].mean() > 0.9  # neither of the others gets there


def test_weak_queries_do_at_least_as_well_as_strict(curves):
    assert (
        curves["information", "weak"][:, 1:].mean() >= curves["information", "strict"][:, 1:].mean()
    )


def test_alignment_starts_at_the_prior_and_has_one_entry_per_query(curves):
    for curve in curves.values():
        assert curve.shape == (len(SEEDS), N_QUERIES + 1)
        assert abs(curve[:, 0].mean()) < 0.1  # uniform prior: no direction preferred


def test_same_seed_same_run(synthetic):
    config = SimulationConfig(n_queries=5, n_demos=1)
    a, b = simulate(synthetic, config, seed=3), simulate(synthetic, config, seed=3)
    assert a.answers == b.answers and a.alignment == b.alignment
    assert a.true_weights == b.true_weights
    assert simulate(synthetic, config, seed=4).true_weights != a.true_weights


def test_demonstrations_inform_the_prior(synthetic):
    learner = LearnerSpec(beta=BETA, beta_demo=5.0)
    no_demo = SimulationConfig(learner=learner, n_queries=0)
    demo = SimulationConfig(learner=learner, n_queries=0, n_demos=3)
    before = np.mean([simulate(synthetic, no_demo, seed=s).alignment[0] for s in range(5)])
    after = np.mean([simulate(synthetic, demo, seed=s).alignment[0] for s in range(5)])
    assert after > before + 0.3


def test_history_records_and_dropped_answers(synthetic):
    learner = Learner.from_spec(LearnerSpec(exclude_asked=False), synthetic, rng=0)
    user = SimulatedUser(np.array([0.5, 0.5, -0.5, 0.5]), Weak(), rng=1)
    history = learner.run(
        user, max_queries=6, true_weights=user.weights, use_answer=lambda answer: answer != 2
    )
    assert len(history.records) == 6
    dropped = [r for r in history.records if not r.used]
    assert learner.belief.n_answers == 6 - len(dropped)
    assert set(learner.excluded) == {r.index for r in dropped}
    for r in history.records:
        assert r.seconds_select > 0 and r.seconds_sample >= 0
        assert r.objective == pytest.approx(r.value - r.cost)
        assert len(r.options) == 2


@pytest.mark.parametrize("acquisition", ["information", "volume", "random"])
def test_the_learner_never_asks_a_query_twice_by_default(acquisition):
    # A tiny set (6 pairs) and a strong belief make re-asking the best query tempting.
    features = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5], [-1.0, 0.2]])
    query_set = QuerySet.from_features(features)
    spec = LearnerSpec(choice="strict", beta=5.0, acquisition=acquisition)
    learner = Learner.from_spec(spec, query_set, rng=3)
    user = SimulatedUser(np.array([1.0, 0.0]), Strict(beta=5.0), rng=4)
    history = learner.run(user, max_queries=6)
    asked = [r.index for r in history.records]
    assert sorted(asked) == list(range(6))  # every pair once, then the set is used up


class _Recording:
    """A query source that records the thread budget each selection gets."""

    def __init__(self, query_set):
        self.inner, self.threads = query_set, []

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def select(self, *args, n_threads=None, **kwargs):
        self.threads.append(n_threads)
        return self.inner.select(*args, n_threads=n_threads, **kwargs)


def test_n_threads_reaches_every_selection_and_does_not_change_the_choice():
    # Enough candidates for several chunks, so that threads really split the scan.
    pairs = QuerySet.from_queries(np.random.default_rng(1).normal(size=(5000, 2, 4)))
    runs = {}
    for threads in (1, 2):
        user = SimulatedUser(np.array([0.5, -0.5, 0.5, 0.5]), Weak(), rng=0)
        source = _Recording(pairs)
        learner = Learner.from_spec(LearnerSpec(), source, rng=7, n_threads=threads)
        asked = []
        for _ in range(4):
            selection = learner.select()
            asked.append(selection.index)
            learner.update(selection.index, user(pairs.query(selection.index)))
        assert source.threads == [threads] * 4
        runs[threads] = asked
    assert runs[1] == runs[2]


@pytest.mark.parametrize("bad", [0, -2, 1.5, True])
def test_bad_n_threads_is_rejected_by_name(synthetic, bad):
    with pytest.raises(InputError, match="n_threads"):
        Learner.from_spec(LearnerSpec(), synthetic, n_threads=bad)
