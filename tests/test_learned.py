"""How sure the robot is and how much each weight matters, against brute-force references."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dempref.domains.driver import Driver
from dempref.learned import agreement, choice_share, matters_text, sureness, weights_in_words


def brute_agreement(rewards, estimate):
    agree = total = 0
    n = len(estimate)
    for i in range(n):
        for j in range(i + 1, n):
            sign = np.sign(estimate[i] - estimate[j])
            if sign == 0:
                continue
            for sample in rewards:
                total += 1
                agree += np.sign(sample[i] - sample[j]) == sign
    return agree / total if total else 1.0


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), m=st.integers(1, 6), n=st.integers(2, 12))
def test_agreement_is_the_share_of_pairs_the_samples_order_as_the_estimate(seed, m, n):
    rng = np.random.default_rng(seed)
    rewards = rng.normal(size=(m, n))
    estimate = rewards.mean(axis=0)
    assert agreement(rewards, estimate) == pytest.approx(brute_agreement(rewards, estimate))
    # Scaling the rewards up (any positive factor) changes no order.
    assert agreement(3.0 * rewards, 7.0 * estimate) == pytest.approx(agreement(rewards, estimate))


def test_agreement_is_one_when_every_sample_agrees_and_sampled_pairs_estimate_it():
    rng = np.random.default_rng(1)
    base = rng.normal(size=300)
    assert agreement(np.stack([base, 2 * base, base + 1]), base) == 1.0
    noisy = base + rng.normal(scale=0.8, size=(50, 300))
    exact = agreement(noisy, base, max_pairs=10**6)  # every pair
    sampled = agreement(noisy, base, max_pairs=5_000, rng=0)
    assert sampled == pytest.approx(exact, abs=0.02)
    assert agreement(noisy, base, max_pairs=5_000, rng=0) == sampled  # seeded


def test_sureness_in_words():
    assert sureness(0.97)["level"] == "very sure"
    assert sureness(0.9)["text"].endswith("as you do in 9 of 10 pairs of its trajectories.")
    assert sureness(0.6)["level"] == "unsure"
    assert "over 9 of 10" in sureness(0.99)["text"]


def test_choice_share_is_the_logistic_without_overflow():
    assert choice_share(0.0) == 0.5
    assert choice_share(np.log(4.0)) == pytest.approx(0.8)
    assert choice_share(1e6) == 1.0 and choice_share(-1e6) == 0.0
    assert matters_text(0.8) == "clearly: 8 in 10"
    assert matters_text(0.97) == "a lot: over 9 in 10"


def test_weights_in_words_by_hand():
    # Feature 0 spans 4 between its 2nd and 98th percentiles, feature 1 spans 0.
    trajectories = np.stack([np.linspace(-2.0, 2.0, 1001), np.zeros(1001)], axis=1)
    weights = np.array([[0.2, 0.1], [0.4, -0.1], [0.3, -0.3]])
    words = [Driver.feature_words("lane"), Driver.feature_words("collision")]
    lane, collision = weights_in_words(
        weights, trajectories, ["lane", "collision"], words=words, beta=2.0
    )
    span = 0.98 * 4 - 0.02 * 4  # the quantiles of a uniform grid on [-2, 2]
    assert lane["direction"] == 1 and lane["phrase"] == "keeps closer to the lane centre"
    assert lane["matters"] == pytest.approx(1 / (1 + np.exp(-2.0 * 0.3 * span)))
    assert lane["agree"] == 1.0
    assert collision["direction"] == -1 and collision["phrase"] == (
        "keeps further from the other car"
    )
    assert collision["agree"] == pytest.approx(2 / 3)
    assert collision["matters"] == 0.5  # a feature that never varies decides nothing
