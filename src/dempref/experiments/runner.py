"""Run an experiment's independent runs locally or on Ray, resumably, and write its outputs.

Every run is written to its own JSON file as soon as it finishes (by the
parent process, atomically), so an interrupted sweep resumes from the runs
already written. Run ``r`` of a variant is seeded from the sweep's seed, the
domain and ``r`` only: the results do not depend on the backend or the
number of jobs.
"""

from __future__ import annotations

import json
import multiprocessing
import os
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from dempref.errors import DependencyNotInstalled
from dempref.experiments import get
from dempref.experiments.base import execute, plan
from dempref.experiments.report import write_outputs
from dempref.experiments.spec import RunSpec, Settings
from dempref.files import atomic_write_text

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


def _local(
    name: str, specs: list[RunSpec], settings: Settings
) -> Iterator[tuple[RunSpec, list[dict[str, Any]]]]:
    jobs = settings.jobs or os.cpu_count() or 1
    if jobs == 1 or len(specs) == 1:
        for spec in specs:
            yield spec, _run_one(name, spec, settings)
        return
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = {pool.submit(_run_one, name, spec, settings): spec for spec in specs}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                yield futures[future], future.result()


def _ray(
    name: str, specs: list[RunSpec], settings: Settings
) -> Iterator[tuple[RunSpec, list[dict[str, Any]]]]:
    try:
        import ray
    except ImportError:
        raise DependencyNotInstalled("ray", "ray") from None
    started = not ray.is_initialized()
    if started:
        if settings.address:
            ray.init(address=settings.address, log_to_driver=False)
        else:
            ray.init(
                num_cpus=settings.jobs or os.cpu_count() or 1,
                log_to_driver=False,
                include_dashboard=False,
            )
    try:
        remote = ray.remote(_run_one)
        refs = {remote.remote(name, spec, settings): spec for spec in specs}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield refs[ref], ray.get(ref)
    finally:
        if started:
            ray.shutdown()


def _prepare_query_sets(module: Any, specs: list[RunSpec], settings: Settings) -> None:
    """Generate (or find in the cache) each domain's query set once, before the workers."""
    from dempref.generation import cached_query_set

    for domain in dict.fromkeys(spec.domain for spec in specs):
        cached_query_set(
            domain,
            settings.query_set_size,
            seed=settings.seed,
            jobs=settings.jobs,
            cache_dir=settings.cache_dir,
        )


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
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    specs = plan(module, settings)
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
        backend = _ray if settings.backend == "ray" else _local
        for spec, result in backend(name, pending, settings):
            _write_rows(out, spec, result)
            rows[spec] = result
            if progress:
                progress(len(rows), len(specs))
    ordered = [row for spec in specs for row in rows[spec]]
    return write_outputs(module, ordered, settings, out)
