"""Trade-offs in a query set: the share of queries in which two features point opposite ways,
against a brute-force count."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dempref.core.tradeoffs import opposite_shares
from dempref.errors import InputError


def brute(queries, scale, similar=0.15):
    n, _, d = queries.shape
    out = np.zeros((d, d))
    for q in queries:
        diff = q[0] - q[1]
        for i in range(d):
            for j in range(d):
                clear = abs(diff[i]) >= similar * scale[i] and abs(diff[j]) >= similar * scale[j]
                out[i, j] += clear and diff[i] * diff[j] < 0
    return out / n


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 40), d=st.integers(1, 5))
def test_opposite_shares_match_a_brute_force_count(seed, n, d):
    rng = np.random.default_rng(seed)
    queries = rng.normal(size=(n, 2, d)).round(1)  # rounding makes ties and zero differences
    scale = queries.reshape(-1, d).std(axis=0)
    shares = opposite_shares(queries, scale)
    np.testing.assert_allclose(shares, brute(queries, scale))
    np.testing.assert_allclose(shares, shares.T)
    assert np.all(np.diag(shares) == 0)
    np.testing.assert_allclose(opposite_shares(queries, scale, chunk=3), shares)


def test_features_that_always_move_together_never_trade_and_opposite_ones_always_do():
    t = np.linspace(-1, 1, 50)
    a = np.stack([t, 2 * t, -t], axis=1)  # features 0 and 1 together, 2 against both
    queries = np.stack([a, a[::-1]], axis=1)
    shares = opposite_shares(queries)
    assert shares[0, 1] == 0
    assert shares[0, 2] == shares[1, 2] > 0.8  # all but the near-equal middle queries


def test_bad_queries_are_refused_by_name():
    with pytest.raises(InputError, match="two options per query"):
        opposite_shares(np.zeros((4, 3, 2)))
    with pytest.raises(InputError, match="`scale` must have shape"):
        opposite_shares(np.zeros((4, 2, 2)), scale=np.ones(3))
