"""The rules of the demo-term and app-cost experiments: the default demonstration term's
choice, and the tuning of the app's cost of a question (against brute force)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dempref.experiments import app_cost, demo_term
from dempref.experiments.results import Table


def _rows(domain, variant, curves):
    return [
        {"domain": domain, "variant": variant, "run": run, "query": q, "alignment": value}
        for run, curve in enumerate(curves)
        for q, value in enumerate(curve)
    ]


def _table(candidate_shift, *, n=16, domains=("driver", "lds"), seed=0):
    """Paper-form curves plus noise, and candidates shifted from them per domain."""
    rng = np.random.default_rng(seed)
    rows = []
    for domain in domains:
        paper = np.clip(rng.uniform(0.2, 0.6, (n, 1)) + np.linspace(0, 0.4, 26), -1, 1)
        rows += _rows(domain, demo_term.PAPER, paper)
        for candidate in demo_term.CANDIDATES:
            shift = candidate_shift(domain, candidate)
            noise = rng.normal(0, 0.02, paper.shape)
            rows += _rows(domain, candidate, paper + shift + noise)
    return Table(rows)


def test_the_first_candidate_that_is_never_worse_is_chosen():
    first, second = demo_term.CANDIDATES
    table = _table(lambda d, c: 0.05)
    assert demo_term.decision(table) == (first, {first: True, second: True})
    # The first candidate is clearly worse in one domain: the second is chosen.
    table = _table(lambda d, c: -0.1 if (d, c) == ("lds", first) else 0.05)
    chosen, passed = demo_term.decision(table)
    assert chosen == second and passed == {first: False, second: True}
    worse = demo_term.worse_cells(table, "lds", first)
    assert [c["query"] for c in worse] == list(demo_term.CHECKPOINTS)
    assert all(c["worse"] and c["p"] < 0.05 for c in worse)
    # Both worse somewhere: the paper's form stays.
    table = _table(lambda d, c: -0.1 if d == "driver" else 0.0)
    assert demo_term.decision(table)[0] == demo_term.PAPER


def test_a_candidate_a_little_below_but_not_significantly_passes():
    first = demo_term.CANDIDATES[0]
    rng = np.random.default_rng(1)
    n = 16
    paper = rng.uniform(0.3, 0.9, (n, 26))
    ours = paper + rng.normal(0, 0.2, paper.shape)
    ours[:, :] -= ours.mean(axis=0) - paper.mean(axis=0) + 0.005  # mean 0.005 below
    table = Table(_rows("driver", demo_term.PAPER, paper) + _rows("driver", first, ours))
    cells = demo_term.worse_cells(table, "driver", first)
    assert all(c["difference"] < 0 and not c["worse"] for c in cells)


def test_the_session_outcome_is_the_rule_applied_afterwards():
    alignment = np.array([[0.2, 0.5, 0.7, 0.8, 0.9], [0.6, 0.6, 0.7, 0.7, 0.7]])
    gains = np.array([[np.nan, 0.9, 0.5, 0.3, 0.1], [np.nan, 0.2, 0.15, 0.1, 0.05]])
    stops, share = app_cost.session_outcomes(alignment, gains, 0.4)
    assert stops.tolist() == [2, 0]  # the gain 0.3 < 0.4 before question 3; 0.2 before 1
    np.testing.assert_allclose(share, [0.7 / 0.9, 0.6 / 0.7])
    stops, share = app_cost.session_outcomes(alignment, gains, 0.0)
    assert stops.tolist() == [4, 4] and share.tolist() == [1.0, 1.0]


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 9), limit=st.integers(1, 12))
def test_the_tuned_cost_is_the_largest_that_keeps_every_smaller_one_on_target(seed, n, limit):
    rng = np.random.default_rng(seed)
    alignment = np.cumsum(rng.uniform(-0.05, 0.2, (n, limit + 1)), axis=1) + 0.3
    gains = np.c_[np.full(n, np.nan), np.sort(rng.uniform(0, 1, (n, limit)), axis=1)[:, ::-1]]
    gains[:, 1:] = np.round(gains[:, 1:], 3)  # ties between users and questions
    epsilon = app_cost.tuned_cost(alignment, gains)

    def on_target(cost):
        return np.median(app_cost.session_outcomes(alignment, gains, cost)[1]) >= app_cost.TARGET

    # Brute force over a fine grid of costs: every cost up to the tuned one is on target,
    # and (unless no cost ever fails) some cost within 1e-4 above it is not.
    grid = np.linspace(0, 1.2, 2401)
    assert all(on_target(c) for c in grid[grid <= epsilon])
    failing = [c for c in grid if not on_target(c)]
    if failing:
        first_failure = min(failing)
        assert epsilon <= first_failure and first_failure - epsilon <= 5e-4 + 1e-4
    assert epsilon == np.floor(epsilon * 1e4) / 1e4


def test_app_cost_follows_the_app():
    from dempref.app import config, facts

    assert app_cost.DEFAULT_QUERIES == config.default_config()["max_queries"]
    offer = config.Offer(domains=("driver",))
    assert app_cost.app_set_size("driver") == offer.n_queries  # a fast robot
    assert app_cost.app_set_size("fetch") == offer.sim_queries  # a simulator
    spec = app_cost.session_spec("fetch", "linear")
    assert spec == config.learner_spec(
        config.default_config() | {"domain": "fetch", "reward": "linear", "cost": 0.0}
    )
    assert spec.demo_likelihood == "inclusive" and spec.beta_demo is None
    assert app_cost.PREVIOUS_COSTS["linear"].keys() == facts.default_costs("linear").keys()


def test_a_gallery_pick_is_one_of_the_tries_shown_and_follows_the_persons_reward():
    from dempref.core.choice import Weak
    from dempref.domains import make
    from dempref.experiments.spec import Settings
    from dempref.queries.sets import QuerySet
    from dempref.users import SimulatedUser

    env = make("lds")
    features = env.batch_features(env.sample_params(400, rng=0))
    env.close()
    query_set = QuerySet.from_features(features, max_pairs=1000, rng=0)
    weights = np.ones(query_set.d) / np.sqrt(query_set.d)
    picks = []
    for i in range(60):
        person = SimulatedUser(weights, Weak(beta=1.0), rng=i)
        demo = app_cost.demonstration(
            person, "lds", query_set, np.random.default_rng(i).bit_generator.seed_seq, Settings()
        )
        assert demo.shape == (1, query_set.d)
        assert any(np.array_equal(demo[0], t) for t in query_set.trajectory_features)
        picks.append(float(demo[0] @ weights))
    # Better than a random try of the set on average: the person picks by their reward.
    random_try = float(np.mean(query_set.trajectory_features @ weights))
    assert np.mean(picks) > random_try


@pytest.mark.parametrize("reward", ["linear", "gp"])
def test_the_app_cost_tables_report_the_tuned_cost_per_robot(reward):
    rng = np.random.default_rng(0)
    rows = []
    for label in (app_cost.TUNING, app_cost.TEST):
        for run in range(6):
            alignment = np.minimum(1, 0.4 + np.cumsum(rng.uniform(0, 0.08, 6)))
            gains = np.sort(rng.uniform(0.05, 0.6, 5))[::-1]
            for q in range(6):
                rows.append(
                    {
                        "domain": "lds",
                        "variant": label,
                        "run": run,
                        "query": q,
                        "alignment": float(np.r_[0.4, alignment][q]),
                        "objective": "" if q == 0 else float(gains[q - 1]),
                        "reward": reward,
                    }
                )
    text = app_cost.tables(Table(rows))
    assert f"Reward: {reward}." in text
    line = next(line for line in text.splitlines() if line.startswith("| lds |"))
    epsilon = float(line.split("|")[2])
    assert epsilon == app_cost.analyse(Table(rows), reward)["lds"]["epsilon"]
