"""H9 as the paper states it: the rule ends near each user's best cumulative reward."""

import numpy as np
import pytest

from dempref.experiments.stopping import NEAR_BEST, best_ratios, near_best_findings
from dempref.experiments.verdicts import CONTRADICTED, NOT_SIGNIFICANT, OPPOSITE, SUPPORTED


def results(at_stop, best):
    return {"lds": {"at_stop": np.asarray(at_stop, float), "best": np.asarray(best, float)}}


def test_ratios_divide_by_each_users_best_and_score_a_wasted_zero_as_a_miss():
    ratios = best_ratios([2.0, 1.0, 0.0, -0.5, 0.0], [2.0, 4.0, 0.0, 0.0, 3.0])
    np.testing.assert_allclose(ratios, [1.0, 0.25, 1.0, 0.0, 0.0])


def test_a_rule_that_stops_at_every_users_best_is_supported():
    rng = np.random.default_rng(0)
    best = rng.uniform(1, 5, 30)
    (finding,) = near_best_findings(results(best * rng.uniform(0.97, 1.0, 30), best))
    assert finding.verdict == SUPPORTED


def test_a_rule_that_keeps_four_fifths_of_the_best_is_contradicted():
    """Beating a fixed count is not enough: 80 % of each user's best fails the claim."""
    rng = np.random.default_rng(1)
    best = rng.uniform(1, 5, 30)
    (finding,) = near_best_findings(results(best * rng.uniform(0.75, 0.85, 30), best))
    assert finding.verdict == CONTRADICTED
    assert "opposite direction" in finding.statistic
    assert finding.p_shown[1] == pytest.approx(finding.p_holm_opposite)
    assert finding.p_shown[1] < 0.05 < finding.p_holm


@pytest.mark.parametrize("centre, expected", [(0.96, NOT_SIGNIFICANT), (0.94, OPPOSITE)])
def test_a_rule_too_close_to_call_is_not_significant_on_the_side_of_its_mean(centre, expected):
    rng = np.random.default_rng(2)
    best = np.ones(8)
    at_stop = centre + rng.normal(0, 0.05, 8)
    at_stop += centre - at_stop.mean()  # the mean exactly at `centre`
    (finding,) = near_best_findings(results(at_stop, best))
    assert finding.verdict == expected
    assert abs(centre - NEAR_BEST) == pytest.approx(0.01)
