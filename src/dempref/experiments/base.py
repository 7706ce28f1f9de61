"""What every experiment module provides, and the defaults they share.

An experiment is a module with ``NAME``, ``TITLE``, ``DOMAINS``,
``DEFAULT_QUERIES``, ``variants(protocol)`` (label -> options of
:func:`~dempref.experiments.common.learning_rows` under a protocol of its ``PROTOCOLS``,
or ``None`` for a custom sweep), and optionally ``PROTOCOLS``,
``run(spec, settings)``, ``figures(table, out_dir)``,
``findings(table)``, ``tables(table)`` and ``DEFAULT_RUNS`` /
``PAPER_RUNS``; :func:`plan` and the runner do the rest.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

from dempref.experiments.common import learning_rows
from dempref.experiments.spec import RunSpec, Settings

DEFAULT_RUNS = 16


def runs_of(module: ModuleType, settings: Settings) -> int:
    """Runs per (domain, variant)."""
    return settings.runs or getattr(module, "DEFAULT_RUNS", DEFAULT_RUNS)


def variants_of(module: ModuleType, settings: Settings) -> dict[str, dict[str, Any]]:
    """The variants of an experiment under the sweep's protocol: label -> options, the
    protocol's options first and each variant's own over them."""
    if settings.protocol is None:
        return module.variants(None)
    from dempref.experiments.protocols import protocol_of

    shared = dict(protocol_of(module, settings.protocol).options)
    return {
        label: shared | options for label, options in module.variants(settings.protocol).items()
    }


def plan(module: ModuleType, settings: Settings) -> list[RunSpec]:
    """The runs of an experiment: domains x variants x runs."""
    if hasattr(module, "plan"):
        return module.plan(settings)
    domains = settings.domains or module.DOMAINS
    n_queries = settings.queries or module.DEFAULT_QUERIES
    return [
        RunSpec(module.NAME, domain, label, run, n_queries, tuple(sorted(options.items())))
        for domain in domains
        for label, options in variants_of(module, settings).items()
        for run in range(runs_of(module, settings))
    ]


def execute(module: ModuleType, spec: RunSpec, settings: Settings) -> list[dict[str, Any]]:
    """The rows of one run."""
    if hasattr(module, "run"):
        return module.run(spec, settings)
    return learning_rows(spec, settings, **spec.option_dict)
