import json

import numpy as np
import pytest

from dempref.cli import main
from dempref.core.belief import Belief
from dempref.core.choice import Ranking, Weak, ranking_to_answer
from dempref.datasets import (
    FORMAT,
    VERSION,
    Dataset,
    parse_dataset,
    read_dataset,
    write_dataset,
)
from dempref.errors import InputError


def header(**changes):
    base = {
        "format": FORMAT,
        "version": VERSION,
        "d": 2,
        "feature_names": ["speed", "lane"],
        "choice": {"name": "weak", "beta": 1.0, "delta": 0.5},
    }
    base.update(changes)
    return json.dumps(base)


def record(**fields):
    return json.dumps(fields)


def test_roundtrip_of_a_belief(tmp_path):
    rng = np.random.default_rng(0)
    belief = Belief(3, Weak(beta=2.0, delta=0.3), beta_demo=0.5).with_demonstrations(
        rng.normal(size=(2, 3))
    )
    for answer in (0, 2, 1):
        belief = belief.with_answer(rng.normal(size=(2, 3)), answer)
    dataset = Dataset.from_belief(belief, feature_names=["a", "b", "c"], true_weights=[1, 0, 0])
    path = write_dataset(tmp_path / "session.jsonl", dataset)
    back = read_dataset(path)
    assert back.choice == {"name": "weak", "beta": 2.0, "delta": 0.3}
    assert back.feature_names == ("a", "b", "c") and back.beta_demo == 0.5
    np.testing.assert_array_equal(back.answers, [0, 2, 1])
    np.testing.assert_allclose(back.queries, belief.queries)
    np.testing.assert_allclose(back.demonstrations, belief.demonstrations)
    relearned = back.belief()
    state = rng.normal(size=(5, 3)) * 0.5
    np.testing.assert_allclose(relearned.log_posterior(state), belief.log_posterior(state))


def test_rankings_about_equal_unused_answers_and_trajectories():
    lines = [
        header(choice={"name": "rank", "beta": 1.0}),
        record(kind="query", options=[[1, 0], [0, 1], [0, 0]], ranking=[2, 0, 1]),
        record(kind="query", options=[[1, 1], [0, 1], [0, 2]], answer=5, used=False),
        record(kind="trajectory", features=[0.5, 0.5]),
        record(kind="demonstration", features=[1, 1]),
        "",
    ]
    dataset = parse_dataset(lines)
    assert dataset.answers.tolist() == [ranking_to_answer([2, 0, 1]), 5]
    assert dataset.used.tolist() == [True, False]
    assert dataset.trajectories.shape == (1, 2)
    belief = dataset.belief(demo_likelihood="normalized")
    assert isinstance(belief.choice, Ranking) and belief.n_answers == 1
    assert belief.demo_normalizer.shape == (1, 2)
    weak = parse_dataset(
        [header(), record(kind="query", options=[[1, 0], [0, 1]], answer="about_equal")]
    )
    assert weak.answers.tolist() == [2]


@pytest.mark.parametrize(
    "lines,message",
    [
        ([], "is empty"),
        (["{not json"], "line 1: not valid JSON"),
        ([json.dumps({"format": "other"})], 'must be the header with "format"'),
        ([header(version=VERSION + 1)], "newer than this dempref reads"),
        ([header(d=0)], "`d` must be an integer >= 1"),
        ([header(choice={"name": "pairwise"})], "`choice` must be an object"),
        ([header(feature_names=["x"])], "`feature_names` must be null or 2 strings"),
        ([header(), record(kind="demonstration", features=[1, 2, 3])], "line 2: `features`"),
        ([header(), record(kind="query", options=[[1, 2]], answer=0)], "K >= 2 lists of d = 2"),
        ([header(), record(kind="query", options=[[1, 2], [3, 4]], answer=3)], "out of range"),
        ([header(), record(kind="query", options=[[1, 2], [3, 4]], answer=1.5)], "integer"),
        (
            [
                header(),
                record(kind="query", options=[[1, 2], [3, 4]], answer=0),
                record(kind="query", options=[[1, 2], [3, 4], [5, 6]], answer=0),
            ],
            "line 3: every query of a file has the same number of options",
        ),
        ([header(), record(kind="video")], "`kind` must be"),
        ([header(), record(kind="query", options=[[1, 2], [3, 4]], answer=0, used=1)], "`used`"),
    ],
)
def test_invalid_files_are_rejected_with_the_line_and_field(lines, message):
    with pytest.raises(InputError, match=message):
        parse_dataset(lines, source="x.jsonl")


def test_missing_file():
    with pytest.raises(InputError, match="does not exist"):
        read_dataset("/nonexistent/file.jsonl")


def test_simulate_exports_and_learn_relearns(tmp_path, capsys):
    data = tmp_path / "run.jsonl"
    out = tmp_path / "learned.json"
    args = ["--features", "examples/synthetic.npz", "--max-queries", "5", "--demos", "1"]
    assert main(["simulate", *args, "--samples", "20", "--quiet", "--data-out", str(data)]) == 0
    capsys.readouterr()
    assert main(["learn", "--data", str(data), "--samples", "50", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "learned from 1 demonstrations and 5 weak answers" in printed
    assert "alignment:" in printed  # the file holds the simulated user's weights
    result = json.loads(out.read_text())
    assert len(result["estimate"]) == 4 and len(result["samples"]) == 50


def test_learn_explains_answers_another_model_cannot_read(tmp_path, capsys):
    path = tmp_path / "weak.jsonl"
    path.write_text(
        "\n".join([header(), record(kind="query", options=[[1, 0], [0, 1]], answer=2)]) + "\n"
    )
    assert main(["learn", "--data", str(path), "--choice", "strict"]) == 2
    assert "cannot read them all" in capsys.readouterr().err


def test_learn_relearns_a_file_with_a_gp_reward(tmp_path, capsys):
    data = tmp_path / "run.jsonl"
    out = tmp_path / "learned.json"
    # A rational person (beta 5): 15 answers then say clearly which way the reward points.
    args = [
        "--features",
        "examples/synthetic.npz",
        "--max-queries",
        "15",
        "--demos",
        "1",
        "--beta",
        "5",
    ]
    assert main(["simulate", *args, "--seed", "3", "--quiet", "--data-out", str(data)]) == 0
    capsys.readouterr()
    learn = ["learn", "--data", str(data), "--seed", "5"]
    assert main([*learn, "--reward", "gp", "--gp-features", "100", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "a GP reward (D = 100)" in printed and "estimate (of the linear fits)" in printed
    result = json.loads(out.read_text())
    assert np.asarray(result["samples"]).shape == (100, 100)  # samples of v
    assert np.asarray(result["linear_fits"]).shape == (100, 4)
    assert [f["feature"] for f in result["features"]] == result["feature_names"]
    assert result["reward"]["n_features"] == 100
    # The simulated person's reward is linear: the GP's linear fits point the same way
    # (0.73 to 0.94 over seeds 3-8; a fit that learned nothing would be near 0).
    assert result["alignment"] > 0.6
    assert main([*learn, "--reward", "gp", "--demo-likelihood", "paper"]) == 2
    assert "--demo-likelihood inclusive" in capsys.readouterr().err  # the command's option


def test_a_gp_reward_is_standardized_on_the_options_of_a_file_without_trajectories(tmp_path):
    from dempref.datasets import read_dataset
    from dempref.rewards.gp import GPReward

    path = tmp_path / "answers.jsonl"
    options = [[[0.0, 1.0], [1.0, 0.0]], [[0.5, 0.5], [1.0, 0.0]], [[0.0, 1.0], [0.2, 0.9]]]
    lines = [header()] + [record(kind="query", options=o, answer=0) for o in options]
    path.write_text("\n".join(lines) + "\n")
    dataset = read_dataset(path)
    reference = dataset.reference_set().trajectory_features
    assert len(reference) == 4  # the distinct options shown
    bound = GPReward(n_features=20).bind(dataset.reference_set())
    belief = dataset.belief(reward=bound)
    assert belief.d == 20 and belief.n_answers == 3
    np.testing.assert_allclose(belief.queries[0], bound.map(np.asarray(options[0])))
    # An unbound GP reward is bound to those trajectories; the linear one needs only d.
    unbound = dataset.belief(reward=GPReward(n_features=20))
    np.testing.assert_array_equal(unbound.queries, belief.queries)
    linear = dataset.belief(reward="linear")
    assert linear.d == 2
    np.testing.assert_array_equal(linear.queries[0], options[0])
