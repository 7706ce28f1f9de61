"""Verdicts that can come out either way: paired tests, Holm correction, constructed tables."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from dempref.experiments.report import findings_table
from dempref.experiments.results import Table, better_findings
from dempref.experiments.verdicts import (
    CONTRADICTED,
    NOT_SIGNIFICANT,
    OPPOSITE,
    SUPPORTED,
    compare,
    holm,
    judge,
)


def brute_force_holm(p):
    """Holm by its definition: reject H_(1..k) while p_(j) <= alpha / (m - j + 1); the
    adjusted p-value of a hypothesis is the smallest alpha at which it is rejected."""
    m = len(p)
    out = []
    for i in range(m):
        # the thresholds at which the step-down procedure's decisions can change
        alphas = np.unique(np.r_[[min(1.0, (m - j) * q) for j, q in enumerate(sorted(p))], 1.0])
        best = 1.0
        for alpha in alphas:
            rejected = set()
            for j, k in enumerate(np.argsort(p, kind="stable")):
                if p[k] * (m - j) <= alpha:
                    rejected.add(int(k))
                else:
                    break
            if i in rejected:
                best = min(best, alpha)
        out.append(best)
    return np.array(out)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=6))
def test_holm_matches_its_step_down_definition(p):
    np.testing.assert_allclose(holm(p), brute_force_holm(p))
    adjusted = holm(p)
    assert np.all(adjusted >= np.asarray(p) - 1e-12) and np.all(adjusted <= 1.0)


def test_holm_of_three_borderline_p_values_is_not_significant():
    np.testing.assert_allclose(holm([0.03, 0.03, 0.03]), [0.09, 0.09, 0.09])
    np.testing.assert_allclose(holm([0.01, 0.04, 0.03]), [0.03, 0.06, 0.06])


def rows_for(domain, variant, values):
    """One query-0 row and one query-1 row per run; the measure is the query-1 alignment."""
    out = []
    for run, value in enumerate(values):
        for query, alignment in ((0, 0.0), (1, value)):
            out.append(
                {"domain": domain, "variant": variant, "run": run, "query": query,
                 "alignment": alignment}
            )  # fmt: skip
    return out


def constructed(shift, n=16, seed=0, domains=("lds",)):
    rng = np.random.default_rng(seed)
    rows = []
    for domain in domains:
        base = rng.uniform(0.3, 0.6, n)
        noise = rng.normal(0.0, 0.05, n)
        rows += rows_for(domain, "a", base + shift + noise)
        rows += rows_for(domain, "b", base)
    return Table(rows)


def verdicts_of(table):
    return {f.domain: f for f in better_findings(table, "H", "a beats b", "a", "b")}


def test_a_clear_improvement_is_supported():
    found = verdicts_of(constructed(0.05))["lds"]
    assert found.verdict == SUPPORTED and found.comparison.p_greater < 0.001


def test_means_that_differ_at_p_above_005_are_not_significant():
    # The mean of "a" is higher, but not significantly: a sign-only rule would say yes.
    for seed in range(40):
        table = constructed(0.012, seed=seed)
        found = verdicts_of(table)["lds"]
        if found.comparison.difference > 0 and found.comparison.p_greater > 0.05:
            break
    else:
        pytest.fail("no seed gave a positive, non-significant difference")
    assert found.verdict == NOT_SIGNIFICANT and not found.supported
    assert found.comparison.mean_a > found.comparison.mean_b
    assert found.comparison.ci_low < 0 < found.comparison.ci_high
    assert "**not significant**" in findings_table([found])


def test_a_significant_reversal_is_contradicted():
    found = verdicts_of(constructed(-0.05))["lds"]
    assert found.verdict == CONTRADICTED and found.comparison.p_less < 0.001


def test_a_small_reversal_is_opposite_not_significant():
    for seed in range(40):
        found = verdicts_of(constructed(-0.005, seed=seed))["lds"]
        if found.comparison.difference < 0 and found.comparison.p_less > 0.05:
            break
    assert found.verdict == OPPOSITE


def test_holm_correction_spans_the_hypothesis_domains():
    # Three domains whose one-sided p-values lie between 0.017 and 0.05: each alone would
    # pass at 0.05, but Holm needs the smallest below 0.05 / 3.
    rng = np.random.default_rng(5)
    pairs = {}
    for domain in ("x", "y", "z"):
        while True:
            b = rng.normal(0, 1, 12)
            a = b + rng.normal(0.45, 1.0, 12)
            p = stats.ttest_rel(a, b, alternative="greater").pvalue
            if 0.02 < p < 0.05:
                pairs[domain] = (a, b)
                break
    found = judge(pairs)
    raw = [v.comparison.p_greater for v in found]
    assert all(p < 0.05 for p in raw)
    np.testing.assert_allclose([v.p_holm for v in found], holm(raw))
    assert all(v.verdict == NOT_SIGNIFICANT for v in found)


def test_the_confidence_interval_covers_the_true_difference_about_95_percent_of_the_time():
    rng = np.random.default_rng(1)
    covered = 0
    trials = 400
    for _ in range(trials):
        b = rng.normal(0, 1, 10)
        a = b + 0.3 + rng.normal(0, 0.5, 10)
        c = compare(a, b)
        covered += c.ci_low <= 0.3 <= c.ci_high
    assert 0.91 <= covered / trials <= 0.985


def test_wilcoxon_is_reported_and_agrees_with_scipy():
    rng = np.random.default_rng(2)
    b = rng.normal(0, 1, 15)
    a = b + rng.normal(0.4, 1, 15)
    c = compare(a, b)
    assert c.p_wilcoxon == pytest.approx(stats.wilcoxon(a - b, alternative="greater").pvalue)
    assert c.p_greater == pytest.approx(stats.ttest_rel(a, b, alternative="greater").pvalue)


@pytest.mark.parametrize(
    "a,b,verdict",
    [
        ([0.5, 0.5, 0.5], [0.5, 0.5, 0.5], OPPOSITE),  # identical runs prove nothing
        ([0.6, 0.6, 0.6], [0.5, 0.5, 0.5], SUPPORTED),  # a constant gain, no spread
        ([0.5], [0.4], NOT_SIGNIFICANT),  # one run is no evidence
        ([np.nan, 0.6, 0.7], [0.5, np.nan, 0.6], NOT_SIGNIFICANT),  # one complete pair
    ],
)
def test_degenerate_inputs_give_a_defined_verdict(a, b, verdict):
    (found,) = judge({"d": (np.array(a), np.array(b))})
    assert found.verdict == verdict
    assert np.isfinite(found.p_holm)


def test_every_verdict_label_can_be_reached():
    reached = set()
    for shift, seed in itertools.product((0.05, 0.012, -0.005, -0.05), range(40)):
        reached |= {f.verdict for f in verdicts_of(constructed(shift, seed=seed)).values()}
        if len(reached) == 4:
            break
    assert reached == {SUPPORTED, NOT_SIGNIFICANT, OPPOSITE, CONTRADICTED}


def test_like_for_like_says_within_two_standard_errors_only_when_it_is():
    """A cell agrees with the authors' saved run exactly when |ours - theirs| <= 2 s.e."""
    from dempref.experiments import demos
    from dempref.experiments.results import Table

    authors = demos.AUTHORS["driver"]
    spread = np.array([-0.02, -0.01, 0.01, 0.02])  # s.e. of the mean = 0.00913
    offsets = {0: 0.0, 1: 0.015, 3: 0.05}  # within (0, 0.015 < 0.018) / outside (0.05)
    rows = []
    for n in (0, 1, 3):
        for run in range(4):
            for q in range(26):
                theirs = dict(zip(demos.AUTHORS_QUERIES, authors[n], strict=True)).get(q, 0.5)
                rows.append(
                    {
                        "domain": "driver",
                        "variant": demos.label(n),
                        "run": run,
                        "query": q,
                        "alignment": theirs + offsets[n] + spread[run],
                    }
                )
    cells = demos.like_for_like(Table(rows))
    assert len(cells) == 3 * len(demos.AUTHORS_QUERIES)
    for cell in cells:
        assert cell["difference"] == pytest.approx(offsets[cell["demos"]])
        assert cell["se"] == pytest.approx(np.std(spread, ddof=1) / 2)
        assert cell["within_2se"] == (cell["demos"] != 3)
