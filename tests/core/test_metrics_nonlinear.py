"""Metrics of learned rewards that are not linear: Kendall tau, normalized regret, and the
alignment of each sample's linear fit."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dempref.core.metrics import alignment, fitted_alignment, kendall_tau, normalized_regret
from dempref.errors import InputError


def brute_force_tau(a, b):
    """(concordant - discordant) / pairs, for values without ties."""
    total = 0
    for i, j in itertools.combinations(range(len(a)), 2):
        total += np.sign(a[i] - a[j]) * np.sign(b[i] - b[j])
    return total / (len(a) * (len(a) - 1) / 2)


@settings(max_examples=40)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 40))
def test_kendall_tau_counts_concordant_pairs(seed, n):
    rng = np.random.default_rng(seed)
    true = rng.normal(size=n)
    learned = true + rng.normal(size=n) * rng.uniform(0, 3)
    assert kendall_tau(learned, true) == pytest.approx(brute_force_tau(learned, true))
    # Any increasing transformation of the learned reward keeps every order.
    assert kendall_tau(np.exp(learned), true) == pytest.approx(kendall_tau(learned, true))
    assert kendall_tau(true, true) == pytest.approx(1.0)
    assert kendall_tau(-true, true) == pytest.approx(-1.0)


def test_a_constant_reward_orders_nothing():
    assert kendall_tau(np.zeros(5), np.arange(5.0)) == 0.0


@settings(max_examples=40)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 50))
def test_normalized_regret_is_the_gap_of_the_learned_pick(seed, n):
    rng = np.random.default_rng(seed)
    true, learned = rng.normal(size=n), rng.normal(size=n)
    pick = int(np.argmax(learned))
    expected = (true.max() - true[pick]) / (true.max() - true.mean())
    assert normalized_regret(learned, true) == pytest.approx(expected)
    assert normalized_regret(true, true) == 0.0
    # A random pick has regret 1 on average over the picks.
    regrets = [normalized_regret(np.eye(n)[i], true) for i in range(n)]
    assert np.mean(regrets) == pytest.approx(1.0)


@settings(max_examples=20)
@given(seed=st.integers(0, 10_000))
def test_fitted_alignment_of_linear_rewards_is_the_alignment(seed):
    rng = np.random.default_rng(seed)
    features, weights = rng.normal(size=(30, 3)), rng.normal(size=(8, 3))
    w_true = rng.normal(size=3)
    rewards = weights @ features.T + rng.normal(size=(8, 1))  # offsets do not matter
    assert fitted_alignment(w_true, rewards, features) == pytest.approx(
        alignment(w_true, weights), abs=1e-9
    )


def test_bad_input_names_the_problem():
    with pytest.raises(InputError, match="same trajectories"):
        kendall_tau(np.zeros(3), np.zeros(4))
    with pytest.raises(InputError, match="N > d"):
        fitted_alignment([1.0, 0.0], np.zeros((2, 2)), np.zeros((2, 2)))
