import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dempref.core.acquisition import get_acquisition, information_gain, volume_removal
from dempref.core.choice import Strict, Weak
from dempref.errors import InputError

finite = st.floats(-3, 3, allow_nan=False, allow_infinity=False)


def probs(model, w, f):
    log_p = model.log_probs(w, f)
    return np.exp(log_p), log_p


def literal_ig2(p):
    """Eq. (IG2) written out with explicit loops."""
    m_count, n, a = p.shape
    out = np.zeros(n)
    for q in range(n):
        total = 0.0
        for k in range(a):
            denom = sum(p[m, q, k] for m in range(m_count))
            for m in range(m_count):
                if p[m, q, k] > 0:
                    total += p[m, q, k] * np.log2(m_count * p[m, q, k] / denom)
        out[q] = total / m_count
    return out


@given(
    arrays(np.float64, (6, 3), elements=finite),
    arrays(np.float64, (5, 2, 3), elements=finite),
    st.sampled_from([Strict(beta=2.0), Weak(beta=2.0, delta=0.5), Weak(delta=0.0)]),
)
def test_information_gain_matches_the_literal_formula_and_is_nonnegative(w, f, model):
    p, log_p = probs(model, w, f)
    ig = information_gain(p, log_p)
    np.testing.assert_allclose(ig, literal_ig2(p), atol=1e-10)
    np.testing.assert_allclose(information_gain(p), ig, atol=1e-12)
    assert np.all(ig >= 0)


@given(
    arrays(np.float64, (8, 3), elements=finite),
    arrays(np.float64, (4, 1, 3), elements=finite),
    st.sampled_from([Strict(), Weak()]),
    st.integers(2, 3),
)
def test_trivial_query_has_zero_information(w, a, model, k):
    if model.name == "weak":
        k = 2
    trivial = np.repeat(a, k, axis=1)
    p, log_p = probs(model, w, trivial)
    np.testing.assert_allclose(information_gain(p, log_p), 0.0, atol=1e-12)


def test_theorem_1_trivial_query_maximizes_volume_removal_for_strict_queries():
    rng = np.random.default_rng(1)
    w = rng.normal(size=(50, 4))
    for k in (2, 3):
        queries = rng.normal(size=(2000, k, 4))
        trivial = np.repeat(queries[:1, :1], k, axis=1)
        p, _ = probs(Strict(), w, np.concatenate([trivial, queries]))
        vr = volume_removal(p)
        assert vr[0] == pytest.approx(1 - 1 / k)
        assert vr[0] >= vr[1:].max() - 1e-12


def test_with_weak_queries_the_trivial_query_is_no_longer_the_maximum():
    rng = np.random.default_rng(2)
    w = rng.normal(size=(50, 4))
    queries = rng.normal(size=(2000, 2, 4)) * 2
    trivial = np.repeat(queries[:1, :1], 2, axis=1)
    p, _ = probs(Weak(delta=1.0), w, np.concatenate([trivial, queries]))
    vr = volume_removal(p)
    assert vr[0] == pytest.approx(1 - 2 / (1 + np.e) ** 2 - (1 - 2 / (1 + np.e)) ** 2)
    assert vr[1:].max() > vr[0] + 0.02


def test_example_1_volume_removal_ties_but_information_gain_prefers_the_separating_query():
    # Half the samples point to +x, half to -x; none cares about y.
    w = np.array([[0.9, 0.0]] * 5 + [[-0.9, 0.0]] * 5)
    q_a = [[0.0, 1.0], [0.0, -1.0]]  # equal utility under every sample
    q_b = [[10.0, 0.0], [-10.0, 0.0]]  # each sample is sure of its answer
    p, log_p = probs(Strict(beta=5.0), w, np.array([q_a, q_b]))
    vr = volume_removal(p)
    assert vr[0] == pytest.approx(vr[1], abs=1e-9)
    ig = information_gain(p, log_p)
    assert ig[0] == pytest.approx(0.0, abs=1e-12)
    assert ig[1] == pytest.approx(1.0, abs=1e-6)


@given(st.integers(2, 5), st.integers(0, 10_000))
def test_information_gain_equals_exact_mutual_information_of_a_discrete_belief(n_support, seed):
    rng = np.random.default_rng(seed)
    support = rng.normal(size=(n_support, 3))
    counts = rng.integers(1, 4, size=n_support)  # belief = multiplicities / total
    samples = np.repeat(support, counts, axis=0)
    queries = rng.normal(size=(6, 2, 3))
    model = Weak(beta=1.5, delta=0.8)
    p, log_p = probs(model, samples, queries)
    ig = information_gain(p, log_p)
    prior = counts / counts.sum()
    p_support = np.exp(model.log_probs(support, queries))  # (S, n, A)
    marginal = np.einsum("s,sna->na", prior, p_support)
    exact = np.einsum("s,sna->n", prior, p_support * np.log2(p_support / marginal[None]))
    np.testing.assert_allclose(ig, exact, atol=1e-10)


def test_acquisition_registry():
    assert get_acquisition("information").supports_stopping
    with pytest.raises(InputError, match="acquisition"):
        get_acquisition("random")  # a selection strategy, not an acquisition
    with pytest.raises(InputError, match="acquisition"):
        get_acquisition("entropy")
