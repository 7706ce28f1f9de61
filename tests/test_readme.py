"""The README's two opening commands are the ones CI and users run."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def opening_commands():
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```(?:bash|sh)\n(.*?)```", text, flags=re.S)
    return [line.strip() for line in blocks[0].splitlines() if line.strip()]


def test_readme_opens_with_exactly_two_commands():
    commands = opening_commands()
    assert len(commands) == 2
    assert commands[0].startswith("pip install") and "dempref " in commands[0]
    assert "pytest" in commands[1] and ".[test]" in commands[1]


def test_ci_runs_the_readme_test_command_verbatim():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert opening_commands()[1] in [line.strip() for line in ci]


def test_the_tour_is_the_learn_example():
    """The README's Python tour is examples/learn.py (tests/test_examples.py runs it)."""
    text = (ROOT / "README.md").read_text()
    tour = text.split("## A tour", 1)[1]
    (block,) = re.findall(r"```python\n(.*?)```", tour.split("\n## ", 1)[0], flags=re.S)
    assert block.strip() in (ROOT / "examples" / "learn.py").read_text()
    assert "from dempref import " in block  # the package's face, not five modules


def test_the_readme_stays_short():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 250, f"README.md has {len(lines)} lines: move detail to docs/"
