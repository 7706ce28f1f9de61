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


def test_the_learning_from_python_examples_run():
    text = (ROOT / "README.md").read_text()
    section = text.split("## Learning from Python", 1)[1].split("\n### ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) >= 2
    namespaces = []
    for block in blocks:  # each on its own: a reader may copy any one of them
        namespace: dict = {}
        exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102 - our own README
        namespaces.append(namespace)
    first, second = namespaces[:2]
    assert first["history"].alignments[-1] > 0.5  # 20 answers teach the direction
    assert second["same"] == second["spec"]
    assert second["faster"].n_samples == 50
