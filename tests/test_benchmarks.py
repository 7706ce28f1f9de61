"""The benchmark scripts run and print their figures (tiny sizes; speed is not checked here)."""

import json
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


def test_playable_benchmark_prints_percentiles_per_robot(tmp_path):
    import os

    import pytest

    if not os.path.exists("/usr/bin/chromium"):
        pytest.skip("/usr/bin/chromium is missing (apt-get install chromium)")
    pytest.importorskip("playwright")
    out = tmp_path / "figures.json"
    done = subprocess.run(
        [sys.executable, str(BENCHMARKS / "playable.py"), "--robots", "driver", "--questions",
         "2", "--think", "0", "--queries", "300", "--cache-dir", str(tmp_path), "--json",
         str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "median on demand / ahead" in done.stdout
    figures = json.loads(out.read_text())
    for mode in ("playable", "reference"):
        latencies = figures[mode]["driver"]["latencies"]
        assert len(latencies) == 2 and all(0 < x < 60 for x in latencies)
