"""The graded choice model (five ordered answers, an ordinal logit) against direct
formulas, the weak and strict models it merges to, brute-force information gain, and a
learner that learns from it."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dempref.bench import naive
from dempref.core.acquisition import get_acquisition, information_gain
from dempref.core.belief import Belief, BeliefSamples, SamplerSettings
from dempref.core.choice import (
    CHOICE_MODELS,
    Strict,
    Weak,
    answered_log_likelihood,
    check_answers,
    make_choice_model,
)
from dempref.core.graded import ABOUT_EQUAL, ANSWER_VALUES, Graded
from dempref.core.kernels import covers, fused_scorer
from dempref.core.objective import Objective
from dempref.core.search import select_query
from dempref.errors import InputError
from dempref.learner_spec import LearnerSpec
from dempref.queries.sets import QuerySet
from dempref.users import SimulatedUser

finite = st.floats(-5, 5, allow_nan=False, allow_infinity=False)
betas = st.floats(0, 50)
deltas = st.floats(0, 10)
margins = st.floats(1e-3, 10)


def sigmoid(x: float) -> float:
    """``1 / (1 + e^{-x})`` in float64, written out (no log space)."""
    return 1.0 / (1.0 + math.exp(-x)) if x > -700 else 0.0


def direct(u: float, tau1: float, tau2: float) -> list[float]:
    """The five probabilities as differences of the cumulative logit, with
    ``u = beta (R_A - R_B)``: P(a <= k) = sigma(theta_k + u)."""
    cumulative = [0.0] + [sigmoid(t + u) for t in (-tau2, -tau1, tau1, tau2)] + [1.0]
    return [cumulative[k + 1] - cumulative[k] for k in range(5)]


def pair_of(u: float) -> np.ndarray:
    """A one-dimensional query whose reward gap R_A - R_B under w = [1] is ``u``."""
    return np.array([[[u / 2], [-u / 2]]])


@given(
    arrays(np.float64, (3, 2), elements=finite),
    arrays(np.float64, (4, 2, 2), elements=finite),
    betas,
    deltas,
    margins,
)
def test_the_probabilities_lie_in_0_1_and_sum_to_one(w, f, beta, delta, margin):
    log_p = Graded(beta=beta, delta=delta, margin=margin).log_probs(w, f)
    assert log_p.shape == (3, 4, 5) and np.all(np.isfinite(log_p)) and np.all(log_p <= 0)
    p = np.exp(log_p)
    np.testing.assert_allclose(p.sum(axis=2), 1.0, atol=1e-12)
    assert np.all((p >= 0) & (p <= 1))


@given(st.floats(-20, 20), st.floats(0.01, 5), st.floats(0.01, 5))
def test_every_grade_has_a_probability_strictly_inside_0_1(u, delta, margin):
    p = np.exp(Graded(delta=delta, margin=margin).log_probs(np.ones((1, 1)), pair_of(u)))[0, 0]
    assert np.all((p > 0) & (p < 1))


def test_the_log_probabilities_are_the_cumulative_logit_written_out():
    for beta in (0.0, 0.5, 1.0, 4.0):
        for delta in (0.0, 0.2, 1.0, 3.0):
            for margin in (0.1, 2.0, 5.0):
                model = Graded(beta=beta, delta=delta, margin=margin)
                for gap in np.linspace(-8, 8, 17):
                    found = np.exp(model.log_probs(np.ones((1, 1)), pair_of(gap))[0, 0])
                    expected = direct(beta * gap, delta, delta + margin)
                    np.testing.assert_allclose(found, expected, atol=1e-13, rtol=1e-10)


def test_the_naive_reference_computes_the_same_probabilities():
    rng = np.random.default_rng(3)
    w, f = rng.normal(size=(6, 3)), rng.normal(size=(9, 2, 3))
    model = Graded(beta=2.0, delta=0.4, margin=1.5)
    np.testing.assert_allclose(
        naive.probabilities(f, w, model), np.exp(model.log_probs(w, f)), atol=1e-14
    )


@given(st.floats(-30, 30), st.floats(0.01, 30), betas, deltas, margins)
def test_a_larger_advantage_of_a_moves_mass_towards_a(u, step, beta, delta, margin):
    """The cumulative probability of 'A at least this much better' grows with u, for every
    grade (stochastic dominance), and so does the probability of 'A much better'."""
    model = Graded(beta=beta, delta=delta, margin=margin)
    low = np.exp(model.log_probs(np.ones((1, 1)), pair_of(u)))[0, 0]
    high = np.exp(model.log_probs(np.ones((1, 1)), pair_of(u + step)))[0, 0]
    assert np.all(np.cumsum(high)[:4] >= np.cumsum(low)[:4] - 1e-15)
    assert high[0] >= low[0] and high[4] <= low[4]


@given(
    arrays(np.float64, (3, 2), elements=finite),
    arrays(np.float64, (4, 2, 2), elements=finite),
    betas,
    deltas,
    margins,
)
def test_merged_grades_are_the_weak_model_with_the_same_delta(w, f, beta, delta, margin):
    """P(0) + P(1), P(2), P(3) + P(4) of the graded model are exactly Weak(beta, delta)'s
    option 0, About Equal and option 1, whatever the margin."""
    p = np.exp(Graded(beta=beta, delta=delta, margin=margin).log_probs(w, f))
    weak = np.exp(Weak(beta=beta, delta=delta).log_probs(w, f))
    np.testing.assert_allclose(p[..., 0] + p[..., 1], weak[..., 0], atol=1e-12)
    np.testing.assert_allclose(p[..., 3] + p[..., 4], weak[..., 1], atol=1e-12)
    np.testing.assert_allclose(p[..., ABOUT_EQUAL], weak[..., 2], atol=1e-12)


@given(
    arrays(np.float64, (3, 2), elements=finite),
    arrays(np.float64, (4, 2, 2), elements=finite),
    betas,
    margins,
)
def test_a_vanishing_about_equal_band_merges_to_the_strict_logit(w, f, beta, margin):
    """delta = 0: About Equal has probability exactly 0 and 'A better' (either grade) is
    the strict model's P(A); delta = 1e-9 is within 1e-9 of it."""
    strict = np.exp(Strict(beta=beta).log_probs(w, f))
    for delta, tolerance in ((0.0, 1e-12), (1e-9, 1e-9)):
        p = np.exp(Graded(beta=beta, delta=delta, margin=margin).log_probs(w, f))
        np.testing.assert_allclose(p[..., 0] + p[..., 1], strict[..., 0], atol=tolerance)
        np.testing.assert_allclose(p[..., 3] + p[..., 4], strict[..., 1], atol=tolerance)
    exact = Graded(beta=beta, delta=0.0, margin=margin).log_probs(w, f)
    assert np.all(np.exp(exact[..., ABOUT_EQUAL]) == 0) and np.all(np.isfinite(exact))


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_no_overflow_or_nan_at_a_gap_of_a_million(dtype):
    w = np.array([[1.0]], dtype=dtype)
    f = np.array([[[5e5], [-5e5]], [[-5e5], [5e5]], [[0.0], [0.0]]], dtype=dtype)
    with np.errstate(over="raise", invalid="raise"):  # underflow to 0 is the answer
        log_p = Graded(beta=1.0).log_probs(w, f)
        big = Graded(beta=1e6, delta=1e6, margin=1e6).log_probs(w, f)
    assert log_p.dtype == dtype and np.all(np.isfinite(log_p)) and np.all(np.isfinite(big))
    assert log_p[0, 0, 0] == 0.0 and log_p[0, 1, 4] == 0.0  # certain "much better"
    assert np.all(log_p[0, 0, 1:] < -1e5) and np.all(log_p[0, 1, :4] < -1e5)
    np.testing.assert_allclose(np.exp(log_p[0, 2]).sum(), 1.0, rtol=1e-6)
    p = np.exp(big.astype(np.float64))
    np.testing.assert_allclose(p.sum(axis=-1), 1.0, rtol=1e-6)


def test_information_gain_is_the_double_sum_over_samples_and_answers():
    """The search's value of each query is eq. (IG2) summed by hand over the samples and
    the five answers, and the search picks its argmax (on the NumPy path: no fused kernel
    covers the graded model)."""
    rng = np.random.default_rng(0)
    weights = rng.normal(size=(7, 3)) / 2
    features = rng.normal(size=(12, 2, 3))
    model = Graded(beta=3.0, delta=0.5, margin=1.0)
    m = len(weights)
    expected = np.zeros(len(features))
    for q in range(len(features)):
        p = [
            direct(3.0 * (weights[i] @ (features[q, 0] - features[q, 1])), 0.5, 1.5)
            for i in range(m)
        ]
        for a in range(5):
            mean = sum(p[i][a] for i in range(m)) / m
            for i in range(m):
                if p[i][a] > 0:
                    expected[q] += p[i][a] * math.log2(p[i][a] / mean) / m
    log_p = model.log_probs(weights, features)
    np.testing.assert_allclose(information_gain(np.exp(log_p), log_p), expected, atol=1e-12)
    information = get_acquisition("information")
    assert not covers(model, information)
    query_set = QuerySet.from_queries(features)
    samples = BeliefSamples(weights)
    assert fused_scorer(query_set, samples, model, information) is None
    with pytest.raises(InputError, match="no fused kernel"):
        fused_scorer(query_set, samples, model, information, kernel="numba")
    selection = select_query(query_set, Objective(samples, model, information))
    assert selection.index == int(np.argmax(expected))
    np.testing.assert_allclose(selection.value, expected.max(), atol=1e-12)
    assert naive.best_query(features, weights, model, "information") == selection.index
    # five answers carry more than weak's three: the best query is worth more bits
    weak_log_p = Weak(beta=3.0, delta=0.5).log_probs(weights, features)
    assert expected.max() > information_gain(np.exp(weak_log_p), weak_log_p).max()


def test_the_belief_weighs_each_answer_by_its_grade_and_learns_delta_and_beta():
    rng = np.random.default_rng(1)
    queries, answers = rng.normal(size=(6, 2, 2)), np.array([0, 1, 2, 3, 4, 2])
    model = Graded()
    w = rng.normal(size=(5, 2)) / 2
    found = answered_log_likelihood(model, w, queries, answers)
    expected = [
        sum(
            math.log(direct(w[i] @ (queries[q, 0] - queries[q, 1]), 1.0, 3.0)[a])
            for q, a in enumerate(answers)
        )
        for i in range(len(w))
    ]
    np.testing.assert_allclose(found, expected, rtol=1e-12)
    belief = Belief(2, model, learn=("delta", "beta"))
    for q, a in zip(queries, answers, strict=True):
        belief = belief.with_answer(q, int(a))
    samples = belief.sample(SamplerSettings(n_samples=100, burn_in=100, n_chains=20), rng=0)
    assert samples.delta.shape == (100,) and 0 <= samples.delta.min()
    assert samples.delta.max() <= 5.0 and samples.beta.max() <= 10.0
    assert np.all(np.isfinite(samples.weights))


def test_answers_grades_options_and_errors():
    model = make_choice_model("graded", beta=2.0, delta=0.5)
    assert CHOICE_MODELS["graded"] is Graded and model == Graded(beta=2.0, delta=0.5)
    assert model.n_answers(2) == 5 and model.about_equal == ABOUT_EQUAL == 2
    assert model.pair_form is None
    assert model.answer_values(2) == list(ANSWER_VALUES)
    assert [model.encode_answer(v, 2) for v in ANSWER_VALUES] == [0, 1, 2, 3, 4]
    assert model.encode_answer(3, 2) == 3
    assert [model.top_option(a, 2) for a in range(5)] == [0, 0, None, 1, 1]
    for bad in (5, -1, True, "A much better", 1.0):
        with pytest.raises(InputError, match="graded query is answered"):
            model.encode_answer(bad, 2)
    with pytest.raises(InputError, match="expected 0 .. 4"):
        check_answers(model, [5], 2)
    with pytest.raises(InputError, match="exactly K = 2"):
        model.log_probs(np.ones((1, 2)), np.ones((1, 3, 2)))
    with pytest.raises(InputError, match="`margin` must be > 0"):
        Graded(margin=0.0)
    with pytest.raises(InputError, match="margin"):
        Graded(margin=-1.0)
    with pytest.raises(InputError, match="delta"):
        Graded(delta=-0.1)


def test_a_learner_spec_of_graded_answers_round_trips_through_json():
    spec = LearnerSpec(choice="graded", beta=2.0, delta=0.5, learn=("delta",), n_samples=50)
    again = LearnerSpec.from_json(spec.to_json())
    assert again == spec and again.choice_model() == Graded(beta=2.0, delta=0.5)


def test_a_simulated_user_samples_every_grade_in_the_models_proportions():
    query = np.array([[0.3, 0.0], [0.0, 0.0]])  # R_A - R_B = 0.3 under w* = (1, 0)
    user = SimulatedUser(np.array([1.0, 0.0]), Graded(), rng=0)
    answers = np.array([user(query) for _ in range(4000)])
    expected = direct(0.3, 1.0, 3.0)
    counts = np.bincount(answers, minlength=5) / len(answers)
    np.testing.assert_allclose(counts, expected, atol=0.025)
    assert user.n_about_equal == int((answers == 2).sum())
    assert user.n_wrong == int((answers >= 3).sum())  # B is worse: a grade for B is wrong
    noiseless = SimulatedUser(np.array([1.0, 0.0]), Graded(), rng=0, beta=math.inf)
    assert {noiseless(query) for _ in range(20)} == {0}  # certain: A much better


def test_twenty_graded_answers_teach_a_known_user_better_than_nothing():
    """Over 6 seeds, 20 information-gain queries from graded answers raise the alignment
    with the user's true weights well above its start (a learner that ignored the answers,
    or read the grades reversed, would not)."""
    from dempref.simulation import SimulationConfig, simulate

    rng = np.random.default_rng(5)
    query_set = QuerySet.from_queries(rng.normal(size=(400, 2, 3)))
    spec = LearnerSpec(choice="graded", n_samples=50)
    start, end = [], []
    for seed in range(6):
        result = simulate(query_set, SimulationConfig(learner=spec, n_queries=20), seed=seed)
        assert result.queries_asked == 20 and set(result.answers) <= set(range(5))
        start.append(result.alignment[0])
        end.append(result.alignment[-1])
    assert np.mean(end) > 0.8 and np.mean(end) > np.mean(start) + 0.3


def test_graded_answers_can_be_read_back_and_relearned(tmp_path):
    from dempref.datasets import read_dataset, write_dataset
    from dempref.simulation import SimulationConfig, simulate

    query_set = QuerySet.from_queries(np.random.default_rng(2).normal(size=(200, 2, 3)))
    spec = LearnerSpec(choice="graded", delta=0.5, n_samples=50)
    result = simulate(query_set, SimulationConfig(learner=spec, n_queries=6), seed=1)
    path = write_dataset(tmp_path / "graded.jsonl", result.to_dataset())
    dataset = read_dataset(path)
    assert dataset.choice == {"name": "graded", "beta": 1.0, "delta": 0.5, "margin": 2.0}
    assert dataset.choice_model() == Graded(delta=0.5)
    np.testing.assert_array_equal(dataset.answers, result.answers)
    belief = dataset.belief()
    assert belief.n_answers == 6 and isinstance(belief.choice, Graded)
    # a person's grades, written as words, read as the integer answers
    header = {"format": "dempref-dataset", "version": 1, "d": 1, "choice": {"name": "graded"}}
    records = [{"kind": "query", "options": [[1.0], [0.0]], "answer": v} for v in ANSWER_VALUES]
    lines = [json.dumps(header)] + [json.dumps(r) for r in records]
    (tmp_path / "words.jsonl").write_text("\n".join(lines) + "\n")
    np.testing.assert_array_equal(read_dataset(tmp_path / "words.jsonl").answers, range(5))
    records[0]["answer"] = "A much better"
    lines = [json.dumps(header)] + [json.dumps(r) for r in records]
    (tmp_path / "wrong.jsonl").write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match="line 2: `answer` must be an integer"):
        read_dataset(tmp_path / "wrong.jsonl")


def test_the_command_line_simulates_and_learns_graded_answers(tmp_path):
    from dempref.cli import main

    features = tmp_path / "set.npz"
    np.savez(features, queries=np.random.default_rng(0).normal(size=(300, 2, 3)))
    data = tmp_path / "graded.jsonl"
    argv = ["simulate", "--features", str(features), "--query", "graded", "--queries", "3",
            "--samples", "50", "--quiet", "--data-out", str(data)]  # fmt: skip
    assert main(argv) == 0
    out = tmp_path / "learned.json"
    assert main(["learn", "--data", str(data), "--samples", "50", "--json", str(out)]) == 0
    learned = json.loads(out.read_text())
    assert learned["choice"]["name"] == "graded" and learned["n_answers"] == 3


def test_the_app_does_not_offer_graded_questions_it_has_no_buttons_for():
    from dempref.app.config import QUERY_TYPES

    assert "graded" not in QUERY_TYPES and {"strict", "weak"} <= set(QUERY_TYPES)


def test_bench_checks_a_graded_selection_against_its_naive_formula():
    from dempref.bench.compare import SelectionCase, bench_selection

    case = SelectionCase("information graded", Graded(), "information")
    (row,) = bench_selection(2000, cases=(case,), repeat=1)
    assert row["kernel"] is False and row["same_choice"] is True

    class Shifted(Graded):  # a subclass may compute something else: refused, not guessed
        pass

    with pytest.raises(InputError, match="Shifted"):
        naive.probabilities(np.zeros((1, 2, 2)), np.zeros((3, 2)), Shifted())


@pytest.mark.parametrize(
    "first", ["dempref.core.graded", "dempref.core.choice", "dempref.bench.naive"]
)
def test_the_model_is_registered_whichever_module_is_imported_first(first):
    look_up = "from dempref.core.choice import CHOICE_MODELS\nprint(CHOICE_MODELS['graded'])"
    code = f"import {first}\n{look_up}"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "Graded" in out.stdout
