"""`import dempref` is a regular package with a version and a lazy public API."""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import dempref

SRC = Path(__file__).resolve().parents[1] / "src"

HEAVY = (
    "numpy",
    "scipy",
    "matplotlib",
    "numba",
    "mujoco",
    "gymnasium",
    "fastapi",
    "importlib.metadata",
)


def run_python(code: str) -> subprocess.CompletedProcess:
    path = os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")])
    env = {**os.environ, "PYTHONPATH": path}
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env
    )


def test_the_issue_one_liner_prints_the_version_and_the_learner():
    done = run_python("import dempref; print(dempref.__version__, dempref.Learner)")
    assert done.returncode == 0, done.stderr
    version, learner = done.stdout.split(maxsplit=1)
    assert version[0].isdigit()
    assert learner.strip() == "<class 'dempref.learner.Learner'>"


def test_importing_dempref_loads_nothing_heavy():
    probe = (
        "import json, sys; import dempref; "
        "ours = sorted(m for m in sys.modules if m.startswith('dempref')); "
        "print(json.dumps(ours, separators=(',', ':')), "
        f"json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
    )
    done = run_python(probe)
    assert done.returncode == 0, done.stderr
    ours, heavy = (json.loads(line) for line in done.stdout.split(" ", 1))
    assert ours == ["dempref", "dempref._moved"], f"`import dempref` imported {ours}"
    assert heavy == [], f"`import dempref` imported {heavy}"


def test_a_name_is_imported_from_its_module_on_first_use():
    done = run_python(
        "import sys, dempref; before = 'dempref.queries.sets' in sys.modules; "
        "q = dempref.QuerySet; print(before, 'dempref.queries.sets' in sys.modules, "
        "q is sys.modules['dempref.queries.sets'].QuerySet)"
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["False", "True", "True"]


def test_the_package_is_one_folder_not_a_namespace():
    # A namespace package merges every `dempref` folder on the path: a module deleted in a
    # clone would still import from an installed copy.
    assert dempref.__file__ is not None
    assert len(list(dempref.__path__)) == 1


def test_all_lists_exactly_the_exports():
    assert len(dempref.__all__) == len(set(dempref.__all__))
    assert set(dempref.__all__) == {"__version__", *dempref._EXPORTS}


@pytest.mark.parametrize("name", dempref.__all__)
def test_every_public_name_resolves(name):
    value = getattr(dempref, name)
    if name == "__version__":
        assert isinstance(value, str) and value
        return
    module = sys.modules[dempref._EXPORTS[name]]
    assert value is getattr(module, name)
    assert name in dir(dempref)


def test_the_readme_names_are_the_library_objects():
    from dempref.core.choice import Weak
    from dempref.domains import make
    from dempref.learner_spec import LearnerSpec
    from dempref.simulation import simulate

    assert (dempref.Weak, dempref.make, dempref.LearnerSpec) == (Weak, make, LearnerSpec)
    assert dempref.simulate is simulate


def test_an_unknown_name_says_where_to_look():
    with pytest.raises(AttributeError, match=r"no attribute 'Lerner'.*dempref\.__all__"):
        dempref.Lerner  # noqa: B018
    assert not hasattr(dempref, "Lerner")


def test_a_module_not_yet_imported_is_named_as_such():
    done = run_python(
        "import dempref\ntry:\n    dempref.datasets\nexcept AttributeError as e:\n    print(e)"
    )
    assert done.returncode == 0, done.stderr
    assert "it is a module not imported yet; `import dempref.datasets` first" in done.stdout


def test_without_the_distribution_the_version_says_unknown(monkeypatch):
    import importlib.metadata

    def missing(name):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "version", missing)
    assert dempref._version() == "0+unknown"


def test_import_time_stays_far_under_the_bound():
    done = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", "import dempref"],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(SRC)},
    )
    assert done.returncode == 0, done.stderr
    line = next(x for x in done.stderr.splitlines() if x.rstrip().endswith("| dempref"))
    cumulative_us = int(line.split("|")[1])
    assert cumulative_us < 300_000, line  # about 5 ms here; 0.3 s is the bound promised


def test_an_old_module_path_gives_the_moved_module_itself_with_a_warning():
    done = run_python(
        "import sys, warnings\n"
        "with warnings.catch_warnings(record=True) as caught:\n"
        "    warnings.simplefilter('always')\n"
        "    import dempref.choice as old\n"
        "    from dempref.gp.features import RandomFeatures\n"
        "import dempref.core.choice as new\n"
        "import dempref.rewards.gp.features as features\n"
        "print(old is new, RandomFeatures is features.RandomFeatures,\n"
        "      sys.modules['dempref.gp.features'] is features,\n"
        "      sorted({w.category.__name__ for w in caught}),\n"
        "      sorted({str(w.message).split('`')[1] for w in caught}))"
    )
    assert done.returncode == 0, done.stderr
    same, same_class, one_copy, categories, named = done.stdout.split(" ", 4)
    assert (same, same_class, one_copy) == ("True", "True", "True")
    assert categories == "['DeprecationWarning']"
    assert "'dempref.choice'" in named and "'dempref.gp.features'" in named


def test_the_old_paths_map_to_the_new_and_the_new_packages_are_not_aliased():
    from dempref import _moved

    assert _moved.new_name("dempref.gp.bench") == "dempref.bench.gp"
    assert _moved.new_name("dempref.gp.belief") == "dempref.rewards.gp.belief"
    assert _moved.new_name("dempref.belief") == "dempref.core.belief"
    assert _moved.new_name("dempref.queries") is None  # a package of that name now
    assert _moved.new_name("dempref.learner") is None  # never moved
    for old, new in _moved.MOVED.items():
        assert importlib.util.find_spec(new) is not None, f"{old} maps to a missing {new}"
