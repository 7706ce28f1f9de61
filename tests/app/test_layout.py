"""The app's rooms stay small, and one module builds a session's learner."""

import re
from pathlib import Path

import dempref.app.config

APP = Path(dempref.app.config.__file__).parent
MAX_LINES = 400


def test_no_module_of_the_session_logic_or_the_routes_grows_past_400_lines():
    modules = [
        *APP.glob("*.py"),
        *(APP / "routes").glob("*.py"),
    ]
    grown = {
        p.relative_to(APP).as_posix(): n
        for p in modules
        # The SQLite store (its schema and queries) is one job of its own, longer.
        if (n := len(p.read_text().splitlines())) > MAX_LINES and p.name != "store.py"
    }
    assert grown == {}


def test_only_the_config_module_builds_a_learner():
    builders = sorted(
        p.relative_to(APP).as_posix()
        for p in APP.rglob("*.py")
        if re.search(r"\b(Learner|Learner\.from_spec|make_learner)\(", p.read_text())
    )
    assert builders == ["config.py"]
