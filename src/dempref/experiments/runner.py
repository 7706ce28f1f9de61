"""Run an experiment's independent runs locally or on Ray, resumably, and write its outputs.

Every run is written to its own JSON file as soon as it finishes (by the
parent process, atomically), so an interrupted sweep resumes from the runs
already written. Run ``r`` of a variant is seeded from the sweep's seed, the
domain and ``r`` only: the results do not depend on the backend or the
number of jobs.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from dempref.errors import InputError
from dempref.experiments import get
from dempref.experiments.base import execute, plan
from dempref.experiments.common import check_variant
from dempref.experiments.report import write_outputs
from dempref.experiments.spec import RunSpec, Settings
from dempref.learner_spec import REWARDS
from dempref.util.files import atomic_write_text
from dempref.util.parallel import run_tasks

Progress = Callable[[int, int], None]


def _run_one(name: str, spec: RunSpec, settings: Settings) -> list[dict[str, Any]]:
    return execute(get(name), spec, settings)


def _write_rows(out_dir: Path, spec: RunSpec, rows: list[dict[str, Any]]) -> None:
    path = out_dir / spec.filename
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(
        path, json.dumps({"spec": spec.__dict__ | {"options": list(spec.options)}, "rows": rows})
    )


def _read_rows(out_dir: Path, spec: RunSpec) -> list[dict[str, Any]] | None:
    path = out_dir / spec.filename
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())["rows"]
    except (ValueError, KeyError):
        return None  # a damaged file is run again


def _prepare_query_sets(module: Any, specs: list[RunSpec], settings: Settings) -> None:
    """Generate (or find in the cache) each domain's query set once, before the workers
    (except the domains whose sets the experiment makes itself, its ``OWN_QUERY_SETS``)."""
    from dempref.queries.generation import cached_query_set

    own = getattr(module, "OWN_QUERY_SETS", ())
    for domain in dict.fromkeys(
        spec.domain for spec in specs if spec.domain not in own and _needs_set(spec)
    ):
        cached_query_set(
            settings.domain_key(domain),
            settings.query_set_size_for(domain),
            seed=settings.seed,
            jobs=settings.jobs,
            cache_dir=settings.cache_dir,
        )


def _needs_set(spec: RunSpec) -> bool:
    """Whether a run searches (or draws from) its domain's discrete query set."""
    options = spec.option_dict
    return options.get("query_source", "set") == "set" or (
        options.get("demo_source") == "best-in-set" or options.get("cost_scale") == "typical"
    )


def check_plan(module: Any, specs: list[RunSpec], settings: Settings) -> None:
    """Refuse, before anything runs, a sweep whose reward model an experiment or one of
    its variants cannot take (its ``REWARDS``; default every reward)."""
    if settings.reward not in getattr(module, "REWARDS", REWARDS):
        raise InputError(
            f"experiment {module.NAME!r} does not take reward {settings.reward!r}: "
            f"{module.REWARD_NOTE}; run it with --reward linear."
        )
    seen = set()
    for spec in specs:
        if (spec.variant, spec.options) not in seen:
            seen.add((spec.variant, spec.options))
            check_variant(settings, spec.variant, spec.option_dict)


def write_unavailable(module: Any, protocol: Any, out_dir: str | os.PathLike) -> Path:
    """Write the report and summary of a protocol that is not run on its own (it cannot be,
    or it is another protocol's runs): the report says why."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report = out / "report.md"
    atomic_write_text(
        report,
        f"# {module.TITLE}: the `{protocol.name}` protocol\n\n{protocol.markdown()}",
    )
    summary = {
        "experiment": module.NAME,
        "title": module.TITLE,
        "protocol": protocol.name,
        "unavailable": protocol.unavailable,
        "same_as": protocol.same_as,
        "findings": [],
    }
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1))
    return report


def run_experiment(
    name: str, settings: Settings, out_dir: str | os.PathLike, progress: Progress | None = None
) -> dict[str, Path]:
    """Run experiment ``name`` into ``out_dir`` and return the paths it wrote.

    Args:
        name: an experiment of :data:`dempref.experiments.EXPERIMENTS`.
        settings: the sweep's settings.
        out_dir: output folder (created); runs already in it are not run again.
        progress: called with ``(finished runs, all runs)``.
    """
    module = get(name)
    specs = plan(module, settings)
    check_plan(module, specs, settings)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows: dict[RunSpec, list[dict[str, Any]]] = {}
    for spec in specs:
        found = _read_rows(out, spec)
        if found is not None:
            rows[spec] = found
    pending = [spec for spec in specs if spec not in rows]
    if progress:
        progress(len(rows), len(specs))
    if pending:
        _prepare_query_sets(module, pending, settings)
        results = run_tasks(
            _run_one,
            [(name, spec, settings) for spec in pending],
            backend=settings.backend,
            jobs=settings.jobs,
            address=settings.address,
        )
        for position, result in results:
            spec = pending[position]
            _write_rows(out, spec, result)
            rows[spec] = result
            if progress:
                progress(len(rows), len(specs))
    ordered = [row for spec in specs for row in rows[spec]]
    return write_outputs(module, ordered, settings, out)
