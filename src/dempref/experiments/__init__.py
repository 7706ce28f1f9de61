"""The paper's experiments: ``dempref experiment NAME``.

Each experiment is one module; :data:`EXPERIMENTS` maps the command-line
names to them. :func:`dempref.experiments.runner.run_experiment` plans,
executes (locally or on Ray), resumes, and writes results, figures and a
report.
"""

from __future__ import annotations

import importlib
from types import ModuleType

_MODULES = {
    "demos": "demos",
    "irl": "irl",
    "ig-vs-vr": "ig_vs_vr",
    "order": "order",
    "stopping": "stopping",
    "stopping-constant": "stopping_constant",
    "unknown-delta": "unknown_delta",
    "continuous": "continuous",
    "about-equal": "about_equal",
    "calibration": "calibration",
    "nonlinear": "nonlinear",
    "demo-term": "demo_term",
    "app-cost": "app_cost",
}

EXPERIMENTS = tuple(_MODULES)
"""Names of the experiments, in the paper's order."""


def get(name: str) -> ModuleType:
    """The module of experiment ``name``."""
    from dempref.util._checks import check_choice

    check_choice("experiment", name, (*EXPERIMENTS, "all"))
    return importlib.import_module(f"dempref.experiments.{_MODULES[name]}")
