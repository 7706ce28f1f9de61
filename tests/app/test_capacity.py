"""`dempref serve --capacity`: load runs of simulated people on fresh servers, and the sweep
to the most people whose next question stays within the target."""

import subprocess
import sys

import pytest

from dempref.app.capacity import passes, sweep


def fake_run(limit, calls):
    """A load run whose p95 stays within 1 s up to ``limit`` people."""

    def measure(n):
        calls.append(n)
        return {"sessions": n, "finished": True, "lost": 0, "duplicated": 0, "unexpected": 0,
                "next_p95_s": 0.5 if n <= limit else 2.0}  # fmt: skip

    return measure


@pytest.mark.parametrize("limit", [0, 7, 20, 33, 150, 1000])
def test_the_sweep_brackets_the_largest_passing_count_within_its_bounds(limit):
    calls = []
    good, bad, tried = sweep(fake_run(limit, calls), 10, max_sessions=400, max_runs=8)
    assert len(calls) == len(set(calls)) <= 8  # each count once, the runs bounded
    assert good <= limit and (bad is None or bad > limit)
    assert good == 0 or passes(tried[good], 1.0)
    if bad is not None and len(calls) < 8:  # not cut short: within 10 % of the limit
        assert bad - good <= max(1, good // 10)
    if limit >= 400:
        assert good == 400 and bad is None


def test_a_run_that_lost_an_answer_does_not_pass():
    ok = {"finished": True, "lost": 0, "duplicated": 0, "unexpected": 0, "next_p95_s": 0.2}
    assert passes(ok, 1.0)
    assert not passes({**ok, "lost": 1}, 1.0) and not passes({**ok, "next_p95_s": 1.5}, 1.0)
    assert not passes({**ok, "finished": False}, 1.0)


def test_serve_capacity_measures_this_host_and_says_how_many_people_it_holds(tmp_path):
    pytest.importorskip("uvicorn")
    done = subprocess.run(
        [sys.executable, "-m", "dempref", "serve", "--capacity", "--query-set-size", "2000",
         "--capacity-runs", "2", "--capacity-answers", "2", "--capacity-think", "0.2",
         "--capacity-start", "2", "--cache-dir", str(tmp_path / "cache")],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "This host holds about " in done.stdout and " people at once" in done.stdout
    assert "Host speed: query selection by weak information gain" in done.stdout
    assert "2 people: next question p50" in done.stderr  # each run as it ends
    assert "0 lost or duplicated" in done.stderr


def test_serve_capacity_refuses_bad_bounds(tmp_path):
    from dempref.cli import main

    assert main(["serve", "--capacity", "--capacity-runs", "0"]) == 2
