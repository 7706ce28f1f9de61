"""The run driver (SimulatedRun): its records against hand-written loops, and the
``dempref simulate`` result as a view of them."""

from dataclasses import asdict, replace

import numpy as np
import pytest

from dempref import runs
from dempref.errors import InputError, InputTypeError
from dempref.learner import History, make_learner
from dempref.learner_spec import LearnerSpec
from dempref.queries.sets import QuerySet
from dempref.rewards.base import make_belief, reward_alignment
from dempref.runs import SeedTree, SimulatedRun, simulated_user
from dempref.simulation import SimulationConfig, simulate, simulate_iter

SPECS = {
    "weak-information": LearnerSpec(n_samples=20),
    "strict-volume": LearnerSpec(choice="strict", acquisition="volume", n_samples=20),
    "weak-cost": LearnerSpec(cost=0.4, n_samples=20, beta=2.0),
    "strict-batch": LearnerSpec(choice="strict", batch_size=2, n_samples=20),
}
TIMINGS = ("seconds_select", "seconds_sample")


@pytest.fixture(scope="module")
def synthetic():
    return QuerySet.from_features(np.random.default_rng(7).normal(size=(40, 3)))


def untimed(record):
    return {k: v for k, v in asdict(record).items() if k not in TIMINGS}


def user_and_demos(spec, query_set, seeds, n_demos):
    user = simulated_user(spec, query_set.d, seeds)
    demos = runs.demonstrations(
        user, n_demos, source="best-in-set", query_set=query_set, seed=seeds.demonstrations
    )
    return user, demos


@pytest.mark.parametrize("seed", [0, 3])
@pytest.mark.parametrize("name", SPECS)
def test_the_driver_runs_the_learners_own_loop(synthetic, name, seed):
    # Reference: the loop by hand, a learner of the learner's seed iterated with the truth.
    spec, seeds = SPECS[name], SeedTree.of_run(seed)
    user, demos = user_and_demos(spec, synthetic, seeds, 1)
    run = SimulatedRun(spec, synthetic, user, seeds=seeds, demonstrations=demos)
    records = list(run.iterate(max_queries=5))

    twin, _ = user_and_demos(spec, synthetic, SeedTree.of_run(seed), 1)
    learner = make_learner(
        spec, synthetic, np.random.default_rng(seeds.learner), demonstrations=demos
    )
    history = History()
    expected = list(
        learner.iterate(twin, max_queries=5, true_weights=twin.weights, history=history)
    )

    assert records[0].number == 0 and records[0].query is None
    assert [r.alignment for r in records] == history.alignments
    assert [untimed(r.query) for r in records[1:]] == [untimed(r) for r in expected]
    assert [r.number for r in records[1:]] == [r.number for r in expected]
    assert run.history.stopped_early == history.stopped_early
    np.testing.assert_array_equal(run.samples.weights, learner.samples.weights)
    # Each record judges its own answer (a batch's answers all come before its records).
    for r in records[1:]:
        query = synthetic.query(r.query.index)
        assert r.wrong == twin.is_wrong(query, r.query.answer)
        assert r.about_equal == (r.query.answer == twin.choice.about_equal)
    assert sum(r.wrong for r in records) == user.n_wrong == twin.n_wrong


def test_a_cost_ends_the_run_by_the_stopping_rule_unless_stopping_is_off(synthetic):
    spec = LearnerSpec(cost=5.0, n_samples=20)  # more than any query's bits
    seeds = SeedTree.of_run(1)
    stopped = SimulatedRun(spec, synthetic, simulated_user(spec, 3, seeds), seeds=seeds)
    assert [r.number for r in stopped.iterate(max_queries=4)] == [0]
    assert stopped.history.stopped_early
    seeds = SeedTree.of_run(1)
    full = SimulatedRun(spec, synthetic, simulated_user(spec, 3, seeds), seeds=seeds)
    records = list(full.iterate(max_queries=4, stopping=False))
    assert [r.number for r in records] == [0, 1, 2, 3, 4]
    assert all(r.query.objective < 0 for r in records[1:])


@pytest.mark.parametrize("seed", [0, 2])
@pytest.mark.parametrize("name", ["weak-information", "strict-volume"])
def test_simulate_is_a_view_of_the_driver(synthetic, name, seed):
    spec = SPECS[name]
    config = SimulationConfig(learner=spec, n_queries=4, n_demos=1)
    items = list(simulate_iter(synthetic, config, seed=seed, demo_source="best-in-set"))
    result = items[-1]
    seeds = SeedTree.of_run(seed)
    user, demos = user_and_demos(spec, synthetic, seeds, 1)
    run = SimulatedRun(spec, synthetic, user, seeds=seeds, demonstrations=demos)
    records = list(run.iterate(max_queries=4))

    assert [untimed(q) for q in items[:-1]] == [untimed(r.query) for r in records[1:]]
    assert result.alignment == [r.alignment for r in records]
    assert result.answers == [r.query.answer for r in records[1:]]
    assert result.wrong_answers == sum(r.wrong for r in records)
    assert result.about_equal == sum(r.about_equal for r in records)
    assert [{k: v for k, v in r.items() if k not in TIMINGS} for r in result.records] == [
        untimed(r.query) for r in records[1:]
    ]
    assert result.estimate == run.learner.estimate().tolist()
    # simulate() draws optimized demonstrations, i.e. none without a domain: best-in-set.
    plain = simulate(synthetic, replace(config, n_demos=0), seed=seed)
    run = SimulatedRun(spec, synthetic, simulated_user(spec, 3, SeedTree.of_run(seed)),
                       seeds=SeedTree.of_run(seed))  # fmt: skip
    assert plain.alignment == [r.alignment for r in run.iterate(max_queries=4)]


def _demonstrations_after_by_hand(spec, query_set, user, demos, seeds, n_queries, drop):
    """The evaluation as the experiments first wrote it: a learner without demonstrations
    on child 0 of the learner seed; a belief built beside it, with the demonstrations, fed
    the same answers and sampled from the learner seed (resampled even for a dropped one)."""
    evaluation_rng = np.random.default_rng(seeds.learner)
    learner = make_learner(
        spec, query_set, np.random.default_rng(seeds.learner.spawn(1)[0]), demonstrations=None
    )
    evaluation = make_belief(
        learner.reward,
        learner.choice,
        demonstrations=demos,
        demo_normalizer_size=spec.demo_normalizer_size,
        beta_demo=spec.beta_demo,
        demo_likelihood=spec.demo_likelihood,
        learn=spec.learn,
        delta_max=spec.delta_max,
        beta_max=spec.beta_max,
        beta_demo_max=spec.beta_demo_max,
    )
    samples = evaluation.sample(learner.sampler, rng=evaluation_rng)
    values = [reward_alignment(learner.reward, user.weights, samples)]
    about_equal = user.choice.about_equal
    use = (lambda a: a != about_equal) if drop else None
    for record in learner.iterate(user, max_queries=n_queries, use_answer=use, stopping=False):
        if record.used:
            evaluation = evaluation.with_answer(query_set.query(record.index), record.answer)
        samples = evaluation.sample(learner.sampler, rng=evaluation_rng, init=samples)
        values.append(reward_alignment(learner.reward, user.weights, samples))
    return values, samples


@pytest.mark.parametrize("drop", [False, True])
@pytest.mark.parametrize("seed", [0, 5])
def test_demonstrations_after_measures_a_second_belief_as_first_written(synthetic, seed, drop):
    spec = LearnerSpec(n_samples=20, beta=3.0)
    seeds = SeedTree.of_run(seed)
    user, demos = user_and_demos(spec, synthetic, seeds, 2)
    run = SimulatedRun(
        spec, synthetic, user, seeds=seeds, demonstrations=demos, order="demonstrations-after"
    )
    records = list(run.iterate(max_queries=6, stopping=False, drop_about_equal=drop))

    twin, _ = user_and_demos(spec, synthetic, SeedTree.of_run(seed), 2)
    values, samples = _demonstrations_after_by_hand(
        spec, synthetic, twin, demos, SeedTree.of_run(seed), 6, drop
    )
    assert [r.alignment for r in records] == values
    np.testing.assert_array_equal(run.samples.weights, samples.weights)
    assert not len(run.learner.belief.demonstrations)  # the learner chose without them
    if drop:
        dropped = [r.query for r in records[1:] if not r.query.used]
        assert dropped  # these seeds answer About Equal at least once in 6 queries
        assert all(q.answer == user.choice.about_equal for q in dropped)
        assert set(q.index for q in dropped) <= set(run.learner.excluded)


def test_the_two_orders_agree_before_any_query_and_then_part(synthetic):
    spec = LearnerSpec(n_samples=20)
    first, after = (
        SimulatedRun(
            spec,
            synthetic,
            user,
            seeds=SeedTree.of_run(4),
            demonstrations=demos,
            order=order,
        ).iterate(max_queries=3)
        for order in runs.ORDERS
        for user, demos in [user_and_demos(spec, synthetic, SeedTree.of_run(4), 1)]
    )
    a, b = list(first), list(after)
    assert a[0].alignment == b[0].alignment
    assert [r.alignment for r in a[1:]] != [r.alignment for r in b[1:]]


def test_demonstrations_after_without_demonstrations_measures_the_learner(synthetic):
    spec, seeds = LearnerSpec(n_samples=20), SeedTree.of_run(0)
    run = SimulatedRun(
        spec, synthetic, simulated_user(spec, 3, seeds), seeds=seeds,
        order="demonstrations-after",
    )  # fmt: skip
    records = list(run.iterate(max_queries=2))
    assert [r.alignment for r in records[1:]] == [r.query.alignment for r in records[1:]]
    assert run.samples is run.learner.samples


def test_the_driver_refuses_bad_arguments_by_name(synthetic):
    spec, seeds = LearnerSpec(n_samples=20), SeedTree.of_run(0)
    user = simulated_user(spec, 3, seeds)
    with pytest.raises(InputError, match="`order` must be one of 'demonstrations-first'"):
        SimulatedRun(spec, synthetic, user, seeds=seeds, order="later")
    with pytest.raises(InputTypeError, match="`seeds` must be a dempref.runs.SeedTree; got int"):
        SimulatedRun(spec, synthetic, user, seeds=0)
    with pytest.raises(InputTypeError, match="`user` must be a dempref.users.SimulatedUser"):
        SimulatedRun(spec, synthetic, lambda query: 0, seeds=seeds)
    with pytest.raises(InputTypeError, match="`spec` must be a LearnerSpec"):
        SimulatedRun({"choice": "weak"}, synthetic, user, seeds=seeds)
    run = SimulatedRun(spec, synthetic, user, seeds=seeds)
    with pytest.raises(InputError, match="max_queries"):
        run.iterate(max_queries=-1)  # at the call, not at the first record
    assert len(list(run.iterate(max_queries=1))) == 2
    with pytest.raises(InputError, match="iterated already.*make a new SimulatedRun"):
        run.iterate(max_queries=1)
