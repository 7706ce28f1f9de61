"""The benchmark scripts run and print their figures (tiny sizes; speed is not checked here)."""

import json
import os
import subprocess
import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


def test_generation_benchmark_prints_the_figures_of_each_domain(tmp_path):
    out = tmp_path / "figures.json"
    done = subprocess.run(
        [
            sys.executable,
            str(BENCHMARKS / "generation.py"),
            "--domains",
            "lds,tosser",
            "--sizes",
            "200,400",
            "--physics-queries",
            "6",
            "--json",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert "n =       200" in done.stdout and "n =       400" in done.stdout
    assert "--jobs 2 rate / (2 x single core)" in done.stdout
    rows = json.loads(out.read_text())
    assert [row["domain"] for row in rows] == ["lds", "tosser"]
    assert set(rows[0]["seconds"]) == {"200", "400"}
    tosser = rows[1]
    assert tosser["single_core_traj_per_s"] > 0 and tosser["jobs2_traj_per_s"] > 0
    # The projections follow from the rates: 1,000,000 trajectories at each.
    assert abs(tosser["paper_scale_seconds_2_cores"] * tosser["jobs2_traj_per_s"] - 1e6) < 1


def test_fetch_physics_benchmark_prints_the_breakdown_and_the_hull_trade():
    done = subprocess.run(
        [sys.executable, str(BENCHMARKS / "fetch_physics.py"), "--n", "3", "--hulls", "16"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    for text in ("ms per trajectory", "col_narrow", "contacts disabled", "max_hull_vertices   16"):
        assert text in done.stdout


def test_load_benchmark_counts_answers_and_sweeps_within_its_bounds(tmp_path):
    out = tmp_path / "load.json"
    done = subprocess.run(
        [
            sys.executable,
            str(BENCHMARKS / "load_app.py"),
            "--sessions",
            "2",
            "--answers",
            "2",
            "--queries",
            "2000",
            "--think",
            "0.1",
            "--sweep",
            "--sweep-max",
            "4",
            "--sweep-runs",
            "2",
            "--cache-dir",
            str(tmp_path / "cache"),
            "--json",
            str(out),
        ],  # fmt: skip
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    report = json.loads(out.read_text())
    assert report["run"]["answers_in_db"] == report["run"]["answers_sent"] == 4
    assert report["run"]["lost"] == report["run"]["duplicated"] == 0
    assert [run["sessions"] for run in report["sweep"]] == [2, 4]
    assert report["largest_passing"] in (0, 2, 4)
    assert "largest number of sessions" in done.stdout


def test_upload_memory_benchmark_prints_every_case_and_the_bound():
    done = subprocess.run(
        [sys.executable, str(BENCHMARKS / "upload_memory.py"), "--scale", "0.05"],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    for case in ("tall frames", "many frames", "largest body", "zip bomb", "max features"):
        assert case in done.stdout
    assert "zip bomb: (25,000,000, 2) zeros" in done.stdout and "HTTP 400" in done.stdout
    for bomb, status in [
        ("GIF disposal bomb", 400),
        ("GIF frame bomb", 400),
        ("zip directory bomb", 413),
        ("small directory bomb", 400),
    ]:
        line = next(line for line in done.stdout.splitlines() if line.strip().startswith(bomb))
        assert f"HTTP {status} in" in line, line
    assert "+50 MiB and 2 s per refused upload: held" in done.stdout


def test_reliability_benchmark_prints_both_tables_with_nothing_broken():
    done = subprocess.run(
        [sys.executable, str(BENCHMARKS / "reliability.py"), "--quick"],
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "| HTTP upload (.npz) | 20 |" in done.stdout and "| learn --data | 20 |" in done.stdout
    assert "| SIGKILL during a burst" in done.stdout and "| 2 workers" in done.stdout
    assert "| wrong passwords, a new X-Forwarded-For each (12; limit 5 a minute) | 7 | 7 | 0 |" in (
        done.stdout
    )
    assert (
        "| command-line flags of the round (exit 2, one line naming the flag) | 20 | 20 | 0 |"
        in (done.stdout)
    )


def test_playable_benchmark_prints_percentiles_per_robot(tmp_path):
    import os

    import pytest

    if not os.path.exists("/usr/bin/chromium"):
        pytest.skip("/usr/bin/chromium is missing (apt-get install chromium)")
    pytest.importorskip("playwright")
    out = tmp_path / "figures.json"
    done = subprocess.run(
        [sys.executable, str(BENCHMARKS / "playable.py"), "--robots", "driver", "--rewards",
         "linear", "--questions", "2", "--think", "0", "--queries", "300", "--cache-dir",
         str(tmp_path), "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "median on demand / ahead" in done.stdout
    figures = json.loads(out.read_text())
    for mode in ("playable", "reference"):
        row = figures[mode]["driver/linear"]
        assert len(row["latencies"]) == 2 and all(0 < x < 60 for x in row["latencies"])
        assert 0 < row["result_first_paint"] < 60


def test_first_use_benchmark_prints_seconds_to_the_first_question_per_robot(tmp_path):
    import os

    import pytest

    if not os.path.exists("/usr/bin/chromium"):
        pytest.skip("/usr/bin/chromium is missing (apt-get install chromium)")
    pytest.importorskip("playwright")
    out = tmp_path / "figures.json"
    done = subprocess.run(
        [sys.executable, str(BENCHMARKS / "first_use.py"), "--robots", "lds", "--serve",
         "--queries 2000", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "seconds to the first playable question on a fresh cache" in done.stdout
    assert "dempref serve: connects after" in done.stdout
    (row,) = json.loads(out.read_text())["as is"]
    assert row["robot"] == "lds"
    assert 0 < row["connect"] <= row["first_answer"] and 0 < row["demo_page"] < row["playable"]
    assert {"session created", "question chosen"} <= set(row["marks"])


def test_peak_memory_of_a_selection_counts_from_just_before_it():
    """The selection scans the set in chunks: its peak stays far below a copy of the set."""
    from dempref.bench.compare import peak_memory

    row = peak_memory(1_000_000)  # a 61 MiB query array
    assert row["peak_reset"], "VmHWM could not be reset; the peak would include building the set"
    assert row["before_mib"] <= row["peak_mib"] < row["before_mib"] + row["queries_mib"] / 2


def test_tradeoff_benchmark_prints_each_pair(tmp_path):
    out = tmp_path / "tradeoffs.json"
    done = subprocess.run(
        [sys.executable, str(BENCHMARKS / "tradeoffs.py"), "--domains", "lds",
         "--sessions", "1", "--questions", "2", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        env={**__import__("os").environ, "DEMPREF_CACHE": str(tmp_path / "cache")},
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "| speed of system 1 / distance of system 1 from its target |" in done.stdout
    rows = json.loads(out.read_text())["lds"]
    assert len(rows) == 15 and all(0 <= r["set"] <= 1 for r in rows)


def test_demo_term_causes_runs_its_candidates_and_summarizes_them(tmp_path):
    out = tmp_path / "runs.jsonl"
    env = dict(os.environ, DEMPREF_CACHE=str(tmp_path / "cache"))
    base = [sys.executable, str(BENCHMARKS / "demo_term_causes.py")]
    done = subprocess.run(
        [
            *base,
            "--domain",
            "driver",
            "--users",
            "0-1",
            "--variants",
            "paper1,inc5,lbdinc10,mix0.5-5,nodemo+lb2",
            "--queries",
            "2",
            "--demo-source",
            "gallery6",
            "--query-set-size",
            "300",
            "--gold",
            "2",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
        env=env,
    )
    assert done.returncode == 0, done.stderr
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(rows) == 10 and all(len(r["alignment"]) == 3 for r in rows)
    learned = [r for r in rows if r["variant"] == "lbdinc10"]
    assert all(0 <= b <= 10 for r in learned for b in r["bd_mean"])
    assert all(r["gold"][0][0] == 2 for r in rows)
    summary = subprocess.run(
        [*base, "--summary", str(out), "--ref", "paper1"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        env=env,
    )
    assert summary.returncode == 0, summary.stderr
    assert "vs paper1" in summary.stdout and "beta_D" in summary.stdout
    assert "long sampler q2" in summary.stdout
