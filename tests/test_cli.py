import json
import os
import subprocess
import sys

import numpy as np
import pytest

from dempref.bench.compare import SELECTION_CASES
from dempref.cli import main
from dempref.core.kernels import numba_available

EXAMPLE = "examples/synthetic.npz"


def test_simulate_writes_the_documented_json(tmp_path, capsys):
    out = tmp_path / "run.json"
    code = main(
        [
            "simulate",
            "--features",
            EXAMPLE,
            "--max-queries",
            "4",
            "--demos",
            "1",
            "--seed",
            "2",
            "--json",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    assert "alignment" in capsys.readouterr().out
    result = json.loads(out.read_text())
    for key in [
        "true_weights",
        "estimate",
        "alignment",
        "answers",
        "objective",
        "wrong_answers",
        "about_equal",
        "queries_asked",
        "stopped_early",
        "seconds_per_query",
    ]:
        assert key in result
    assert len(result["alignment"]) == 5 and result["queries_asked"] == 4
    assert len(result["seconds_per_query"]) == 4
    assert np.linalg.norm(result["estimate"]) == pytest.approx(1.0)


def test_simulate_with_a_gp_reward(tmp_path, capsys):
    out = tmp_path / "run.json"
    args = ["simulate", "--features", EXAMPLE, "--reward", "gp", "--gp-features", "40",
            "--gp-lengthscale", "1.5", "--max-queries", "3", "--samples", "20", "--demos", "1",
            "--seed", "2", "--true-weights", "1,0,0,0", "--json", str(out), "--quiet"]  # fmt: skip
    assert main(args) == 0
    assert "gp reward" in capsys.readouterr().out
    result = json.loads(out.read_text())
    # Alignment and the estimate are of each sample's linear fit over the trajectories.
    assert len(result["alignment"]) == 4 and -1 <= result["alignment"][-1] <= 1
    assert len(result["estimate"]) == 4
    assert np.linalg.norm(result["estimate"]) == pytest.approx(1.0)
    main(args[:-2] + [str(tmp_path / "again.json"), "--quiet"])
    again = json.loads((tmp_path / "again.json").read_text())
    assert again["alignment"] == result["alignment"] and again["answers"] == result["answers"]


def test_simulate_with_fixed_weights_cost_and_stopping(tmp_path):
    out = tmp_path / "run.json"
    assert (
        main(
            [
                "simulate",
                "--features",
                EXAMPLE,
                "--max-queries",
                "30",
                "--cost",
                "5",
                "--true-weights",
                "1,0,0,0",
                "--json",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    result = json.loads(out.read_text())
    assert result["stopped_early"] and result["queries_asked"] == 0
    assert result["true_weights"] == [1.0, 0.0, 0.0, 0.0]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--features", "missing.npz"], "does not exist"),
        (["--features", EXAMPLE, "--beta", "-1"], "--beta: must be a number in [0, 1e+06]"),
        (["--features", EXAMPLE, "--delta", "-2"], "--delta: must be a number in [0, 1e+06]"),
        (["--features", EXAMPLE, "--true-weights", "1,2"], "has 2 values"),
        (["--features", EXAMPLE, "--samples", "0"], "--samples: must be an integer in [1, 100000]"),
        (["--features", EXAMPLE, "--gp-features", "50"], "set --reward gp"),
        (["--features", EXAMPLE, "--reward", "gp", "--gp-features", "51"], "an even integer"),
        (["--features", EXAMPLE, "--reward", "gp", "--gp-lengthscale", "x"], "or 'median'"),
        (["--features", EXAMPLE, "--reward", "gp", "--learn", "delta"], "only 'beta_demo'"),
        (["--features", EXAMPLE, "--reward", "gp", "--data-out", "d.jsonl"], "--reward linear"),
        ([], "--features"),
    ],
)
def test_bad_input_exits_nonzero_with_one_line(args, message, capsys):
    assert main(["simulate", "--quiet", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and "Traceback" not in err[0]


def test_npz_missing_keys_is_reported(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    np.savez(bad, something=np.zeros(3))
    assert main(["simulate", "--features", str(bad), "--quiet"]) == 2
    assert "exactly one of the arrays" in capsys.readouterr().err


def test_console_script_and_bench_run(tmp_path):
    out = tmp_path / "bench.json"
    env = {k: v for k, v in os.environ.items() if k != "CI"}  # CI hides bars off a terminal
    done = subprocess.run(
        [sys.executable, "-m", "dempref", "bench", "--queries", "3000", "--json", str(out)],
        capture_output=True,
        text=True,
        check=True,
        env=env,
    )
    assert "| select information strict, 3,000 queries |" in done.stdout
    # Progress on stderr, step by step; stdout holds the table alone.
    for case in SELECTION_CASES:
        assert f"dempref bench: select {case.label}" in done.stderr
    assert "dempref bench: belief update" in done.stderr
    assert done.stdout.startswith("| operation |") and "dempref bench:" not in done.stdout
    rows = json.loads(out.read_text())
    selections = [r for r in rows if r["operation"].startswith("select")]
    assert [r["operation"] for r in selections] == [
        f"select {case.label}" for case in SELECTION_CASES
    ]
    assert all(r["same_choice"] for r in selections)
    # The kernel rows are timed against dempref's NumPy path too, which chooses the same.
    with_kernel = [r for r in selections if r["kernel"]]
    assert len(with_kernel) == (4 if numba_available() else 0)
    assert all(r["numpy_same_choice"] and r["numpy_seconds"] > 0 for r in with_kernel)
    assert all(r["load"] >= 0 for r in rows)


def test_simulate_on_a_domain_end_to_end(tmp_path, monkeypatch):
    monkeypatch.setenv("DEMPREF_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "driver.json"
    assert (
        main(
            [
                "simulate",
                "--domain",
                "driver",
                "--max-queries",
                "10",
                "--query-set-size",
                "2000",
                "--demos",
                "1",
                "--beta-demo",
                "1",
                "--json",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    result = json.loads(out.read_text())
    assert result["queries_asked"] == 10 and len(result["alignment"]) == 11
    assert result["alignment"][-1] > result["alignment"][0]
    assert (tmp_path / "cache" / "query-sets" / "driver-n2000-seed0.npz").is_file()
    assert main(["simulate", "--domain", "nowhere", "--quiet"]) == 2
