"""Every file of examples/ runs on its own and prints what its docs say it does."""

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

NUMBER = r"(-?\d+\.\d+)"
EXPECTED = {
    "learn.py": (rf"alignment after 20 answers: {NUMBER}",),
    "learner_spec.py": (r"spec round-trips through JSON: True", r"refused: `beta` must be"),
    "person_in_the_loop.py": (rf"estimated direction: \[ *{NUMBER}",),
    "simulate.py": (rf"alignment after 10 queries: {NUMBER}",),
    "gp_reward.py": (
        rf"Kendall tau of the GP reward against the true one: {NUMBER}",
        rf"Kendall tau of the linear reward against the true one: {NUMBER}",
    ),
    "gp_spec.py": (
        r"samples of v: \(50, 100\)",
        r"refused: the `gp_\w+`.* settings describe a GP reward",
    ),
    "gym_domain.py": (r"features of 100 random tries: \(100, 2\)",),
}
"""The lines each example must print (a regular expression each, searched in order)."""

NEEDS = {"gym_domain.py": "gymnasium"}
"""The optional package an example needs (its extra is named in the example)."""


def test_every_example_is_checked():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(EXPECTED)


def run_example(name: str) -> list[tuple[str, ...] | str]:
    needed = NEEDS.get(name)
    if needed and importlib.util.find_spec(needed) is None:
        pytest.skip(f"{name} needs {needed}")
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / name)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
        env=env,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    found = []
    for pattern in EXPECTED[name]:
        match = re.search(pattern, done.stdout)
        assert match, f"{name} did not print /{pattern}/; it printed:\n{done.stdout}"
        found.append(match.groups() or match.group(0))
    return found


@pytest.mark.parametrize("name", ["learner_spec.py", "gp_spec.py", "gym_domain.py"])
def test_the_example_runs(name):  # the others are run by the tests of their figures below
    run_example(name)


def test_twenty_answers_teach_the_direction():
    ((alignment,),) = run_example("learn.py")
    assert float(alignment) > 0.8


def test_the_simulated_run_learns():
    ((alignment,),) = run_example("simulate.py")
    assert float(alignment) > 0.5


def test_the_loop_finds_the_leading_weight():
    ((first,),) = run_example("person_in_the_loop.py")
    assert float(first) > 0.5  # the person weighs the first feature most


def test_the_gp_reward_ranks_a_bowl_better_than_a_linear_one():
    (gp,), (linear,) = run_example("gp_reward.py")
    assert float(gp) > float(linear)
