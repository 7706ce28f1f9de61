"""`dempref ... --help` answers without loading the engine, and the option lists it shows
are the library's own."""

import json
import subprocess
import sys

import pytest

from dempref.cli import _names, build_parser

HEAVY = ("numpy", "scipy", "matplotlib", "numba", "tqdm")

PROBE = f"""
import json, sys
from dempref.cli import main
code = main(sys.argv[1:])
print(json.dumps({{"code": code, "loaded": [m for m in {HEAVY!r} if m in sys.modules]}}))
"""


def commands():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return sorted(sub.choices)


@pytest.mark.parametrize("command", ["", *commands()])
def test_help_imports_neither_numpy_nor_scipy_nor_matplotlib(command):
    argv = [command, "--help"] if command else ["--help"]
    done = subprocess.run(
        [sys.executable, "-c", PROBE, *argv],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    usage, _, probe = done.stdout.rpartition("\n{")
    report = json.loads("{" + probe)
    assert report["code"] == 0
    assert "usage: dempref" in usage
    assert report["loaded"] == [], f"`dempref {command} --help` imported {report['loaded']}"


def test_help_of_a_command_still_lists_the_library_choices():
    done = subprocess.run(
        [sys.executable, "-m", "dempref", "simulate", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    for name in ("max-regret", "thompson", "interpretability", "successive-elimination"):
        assert name in done.stdout


def test_the_option_lists_are_the_library_registries():
    from dempref import ranges as _ranges
    from dempref.core.belief import (
        DEFAULT_BETA_DEMO,
        DEMO_LIKELIHOODS,
        LEARNABLE,
        LEARNED,
        describe_beta_demo,
    )
    from dempref.core.choice import CHOICE_MODELS
    from dempref.core.stopping import COSTS
    from dempref.core.strategies import STRATEGY_NAMES
    from dempref.domains import names
    from dempref.domains.base import FEATURE_MAPS
    from dempref.experiments.spec import DEFAULT_BETA, PROTOCOLS
    from dempref.learner_spec import REWARDS
    from dempref.queries.batch import BATCH_METHODS
    from dempref.queries.generation import DEFAULT_CHUNK_SIZE
    from dempref.queries.tuples import DEFAULT_MAX_TUPLES
    from dempref.rewards.gp.kernels import KERNELS
    from dempref.runs import DEMO_SOURCES
    from dempref.simulation import MAX_QUERIES
    from dempref.users import DEFAULT_BETA as USERS_BETA
    from dempref.util._checks import MAX_RATIONALITY
    from dempref.util.parallel import BACKENDS

    assert _names.STRATEGY_NAMES == tuple(STRATEGY_NAMES)
    assert _names.CHOICE_MODELS == tuple(sorted(CHOICE_MODELS))
    assert _names.DEMO_LIKELIHOODS == tuple(DEMO_LIKELIHOODS)
    assert _names.DEFAULT_BETA_DEMO == dict(DEFAULT_BETA_DEMO)
    assert _names.LEARNED == LEARNED
    assert _names.describe_beta_demo() == describe_beta_demo()
    assert _names.COSTS == tuple(sorted(COSTS))
    assert _names.BATCH_METHODS == tuple(sorted(BATCH_METHODS))
    assert _names.DEFAULT_MAX_TUPLES == DEFAULT_MAX_TUPLES
    assert _names.DEFAULT_BETA == USERS_BETA == DEFAULT_BETA
    assert _names.FEATURE_MAPS == tuple(FEATURE_MAPS)
    assert _names.DEMO_SOURCES == tuple(DEMO_SOURCES)
    assert _names.PROTOCOLS == tuple(PROTOCOLS)
    assert (_ranges.MAX_RATIONALITY, _ranges.MAX_QUERIES) == (MAX_RATIONALITY, MAX_QUERIES)
    assert _names.REWARDS is REWARDS  # one definition, the live registry
    assert _names.KERNELS == tuple(KERNELS)
    assert _names.LEARNABLE == tuple(LEARNABLE)
    assert _names.BACKENDS == tuple(BACKENDS)
    assert _names.DEFAULT_CHUNK_SIZE == DEFAULT_CHUNK_SIZE
    assert _names.DOMAINS == tuple(names())
