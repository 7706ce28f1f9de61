"""Fixed commands whose results must not change: the record that a refactoring changed no
result. ``DEMPREF_REGENERATE=1 python -m pytest tests/test_regression.py`` rewrites the
stored results (do it only for an intended change, and say why in the commit).

Timings and temporary paths are left out; every other number must agree to 1e-9.
"""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
STORED = Path(__file__).with_name("regression")
SYNTHETIC = str(ROOT / "examples" / "synthetic.npz")
REGENERATE = os.environ.get("DEMPREF_REGENERATE") == "1"

SIMULATE = {
    "weak-information": ["--query", "weak", "--acquisition", "information"],
    "strict-volume": ["--query", "strict", "--acquisition", "volume"],
    "strict-random": ["--query", "strict", "--acquisition", "random"],
    "weak-maxmin": ["--acquisition", "maxmin"],
    "weak-disagreement": ["--acquisition", "disagreement"],
    "weak-regret": ["--acquisition", "regret"],
    "weak-max-regret": ["--acquisition", "max-regret"],
    "weak-thompson": ["--acquisition", "thompson"],
    "best-of-3": ["--query", "strict", "--k", "3", "--tuples", "300"],
    "rank-3": ["--query", "rank", "--k", "3", "--tuples", "300"],
    "demos-inclusive": ["--demos", "2"],
    "demos-normalized": ["--demos", "2", "--demo-likelihood", "normalized"],
    "demos-paper": ["--demos", "2", "--demo-likelihood", "paper", "--beta-demo", "0.5"],
    "cost-constant": ["--cost", "0.3"],
    "cost-interpretability": ["--cost", "0.5", "--cost-kind", "interpretability"],
    "learn-delta": ["--learn-delta"],
    "batch-greedy": ["--batch-size", "2", "--batch-method", "greedy"],
    "batch-dpp": ["--batch-size", "2", "--batch-method", "dpp"],
    "beta-1": ["--beta", "1", "--delta", "0.5"],
}
DOMAINS = {
    "lds-optimized-demo": ["--domain", "lds", "--demos", "1"],
    "driver-optimized-demo": ["--domain", "driver", "--demos", "1", "--query", "strict"],
    "driver-best-in-set": ["--domain", "driver", "--demos", "1", "--demo-source", "best-in-set"],
}
LEARN = {
    "as-recorded": [],
    "paper-delta": ["--demo-likelihood", "paper", "--delta", "0.5"],
    "more-samples": ["--samples", "50", "--beta", "2"],
}
TIMINGS = {"seconds_per_query", "seconds_select", "seconds_sample", "seconds"}


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """Query sets and demonstrations shared by the commands of this module."""
    return tmp_path_factory.mktemp("regression-cache")


def dempref(*args, cache):
    done = subprocess.run(
        [sys.executable, "-m", "dempref", *args],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
        env=dict(os.environ, DEMPREF_CACHE=str(cache)),
    )
    assert done.returncode == 0, done.stderr
    return done


def strip(value):
    """The value without timings."""
    if isinstance(value, dict):
        return {k: strip(v) for k, v in value.items() if k not in TIMINGS}
    if isinstance(value, list):
        return [strip(v) for v in value]
    return value


def agree(found, stored, where="result"):
    if isinstance(stored, dict):
        assert isinstance(found, dict) and set(found) == set(stored), where
        for key in stored:
            agree(found[key], stored[key], f"{where}.{key}")
    elif isinstance(stored, list):
        assert isinstance(found, list) and len(found) == len(stored), where
        for i, (a, b) in enumerate(zip(found, stored, strict=True)):
            agree(a, b, f"{where}[{i}]")
    elif isinstance(stored, float) and isinstance(found, float | int):
        assert found == pytest.approx(stored, rel=1e-9, abs=1e-12), where
    else:
        assert found == stored, where


def check(name, result):
    path = STORED / f"{name}.json"
    if REGENERATE:
        STORED.mkdir(exist_ok=True)
        path.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
        return
    assert path.is_file(), f"no stored result {path.name}; regenerate with DEMPREF_REGENERATE=1"
    agree(result, json.loads(path.read_text()), name)


def simulate(tmp_path, cache, args, extra=()):
    out = tmp_path / "out.json"
    dempref(
        "simulate", *args, "--queries", "4", "--samples", "40", "--seed", "3",
        "--quiet", "--json", str(out), *extra, cache=cache,
    )  # fmt: skip
    return strip(json.loads(out.read_text()))


@pytest.mark.slow
@pytest.mark.parametrize("name", SIMULATE)
def test_simulate_gives_the_recorded_result(tmp_path, cache, name):
    found = simulate(tmp_path, cache, ["--features", SYNTHETIC, *SIMULATE[name]])
    check(f"simulate-{name}", found)


@pytest.mark.slow
@pytest.mark.parametrize("name", DOMAINS)
def test_simulate_on_a_domain_gives_the_recorded_result(tmp_path, cache, name):
    found = simulate(tmp_path, cache, [*DOMAINS[name], "--query-set-size", "1500"])
    check(f"simulate-{name}", found)


@pytest.mark.slow
@pytest.mark.parametrize("name", LEARN)
def test_learn_gives_the_recorded_result(tmp_path, cache, name):
    data = tmp_path / "run.jsonl"
    args = ["--features", SYNTHETIC, "--demos", "1"]
    simulate(tmp_path, cache, args, ["--data-out", str(data)])
    out = tmp_path / "learned.json"
    dempref("learn", "--data", str(data), "--seed", "5", "--json", str(out), *LEARN[name],
            cache=cache)  # fmt: skip
    check(f"learn-{name}", strip(json.loads(out.read_text())))


def experiment_names():
    from dempref.experiments import EXPERIMENTS

    return EXPERIMENTS


TINY_DOMAINS = {"demos": "driver", "irl": "driver", "calibration": "driver"}


@pytest.mark.slow
@pytest.mark.parametrize("name", experiment_names())
def test_each_experiment_gives_the_recorded_rows(tmp_path, cache, name, monkeypatch):
    from dempref.experiments import irl
    from dempref.experiments.runner import run_experiment
    from dempref.experiments.spec import Settings

    monkeypatch.setattr(irl, "TEST_EVALUATIONS", 300)  # the test-variant optimizations
    monkeypatch.setattr(irl, "N_TEST_RESTARTS", 2)
    settings = Settings(
        runs=2,
        queries=2,
        query_set_size=200,
        samples=20,
        domains=(TINY_DOMAINS.get(name, "lds"),),
        jobs=1,
        cache_dir=cache,
    )
    out = tmp_path / name
    run_experiment(name, settings, out)
    with open(out / "results.csv") as handle:
        rows = [strip(dict(r)) for r in csv.DictReader(handle)]
    summary = json.loads((out / "summary.json").read_text())
    summary.pop("settings")  # holds the temporary folder
    check(f"experiment-{name}", {"rows": rows, "summary": summary})
