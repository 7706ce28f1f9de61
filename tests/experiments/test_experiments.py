"""Every experiment end to end at tiny scale; determinism across jobs and backends."""

import csv
import json
from dataclasses import replace

import numpy as np
import pytest

from dempref.experiments import EXPERIMENTS
from dempref.experiments.common import COLUMNS
from dempref.experiments.runner import run_experiment
from dempref.experiments.spec import RunSpec, Settings
from dempref.experiments.stopping import stopping_query, tuned_epsilon

# Fast domains stand in for the slow ones; irl and demos need a domain with fixed weights.
TINY_DOMAINS = {"demos": ("driver",), "irl": ("driver",), "calibration": ("driver",)}


def tiny(tmp_path, name, **kw):
    return Settings(
        runs=2,
        queries=3,
        query_set_size=300,
        samples=20,
        domains=TINY_DOMAINS.get(name, ("lds",)),
        jobs=1,
        cache_dir=tmp_path / "cache",
        **kw,
    )


def read_rows(path):
    with open(path) as handle:
        return list(csv.DictReader(handle))


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_each_experiment_runs_end_to_end(tmp_path, name, monkeypatch):
    from dempref.experiments import irl

    # The test-variant evaluation of irl optimizes trajectories; a small budget suffices here.
    monkeypatch.setattr(irl, "TEST_EVALUATIONS", 300)
    monkeypatch.setattr(irl, "N_TEST_RESTARTS", 2)
    out = tmp_path / name
    paths = run_experiment(name, tiny(tmp_path, name), out)
    rows = read_rows(paths["results"])
    assert rows and list(rows[0])[: len(COLUMNS)] == list(COLUMNS)
    assert {r["experiment"] for r in rows} == {name}
    alignments = [float(r["alignment"]) for r in rows if r["alignment"] != ""]
    assert alignments and all(-1 <= a <= 1 for a in alignments)  # empty: no weights to align
    asked = {}
    for r in rows:
        if r["query_index"] != "":
            asked.setdefault((r["domain"], r["variant"], r["run"]), []).append(r["query_index"])
    assert asked
    for indices in asked.values():
        assert len(indices) == len(set(indices)), "a query was asked twice in one run"
    summary = json.loads(paths["summary"].read_text())
    assert summary["experiment"] == name and summary["alignment"]
    pngs = [p for key, p in paths.items() if str(p).endswith(".png")]
    assert pngs and all(p.stat().st_size > 5000 for p in pngs)
    report = paths["report"].read_text()
    assert all(p.name in report for p in pngs) and "| domain |" in report


def test_resume_does_not_rerun_finished_runs(tmp_path):
    out = tmp_path / "sweep"
    settings = tiny(tmp_path, "ig-vs-vr")
    first = run_experiment("ig-vs-vr", settings, out)
    files = sorted((out / "runs").rglob("*.json"))
    stamps = {f: f.stat().st_mtime_ns for f in files}
    files[0].unlink()
    second = run_experiment("ig-vs-vr", settings, out)
    assert files[0].exists()
    assert all(f.stat().st_mtime_ns == stamps[f] for f in files[1:])
    strip = lambda rows: [{k: v for k, v in r.items() if k != "seconds"} for r in rows]  # noqa: E731
    assert strip(read_rows(first["results"])) == strip(read_rows(second["results"]))


def _without_seconds(path):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in read_rows(path)]


def test_same_results_with_one_or_two_jobs(tmp_path):
    settings = tiny(tmp_path, "order")
    one = run_experiment("order", settings, tmp_path / "one")
    two = run_experiment("order", replace(settings, jobs=2), tmp_path / "two")
    assert _without_seconds(one["results"]) == _without_seconds(two["results"])


def test_same_results_on_a_local_ray_instance(tmp_path):
    pytest.importorskip("ray")
    settings = tiny(tmp_path, "about-equal")
    local = run_experiment("about-equal", settings, tmp_path / "local")
    remote = run_experiment(
        "about-equal", replace(settings, backend="ray", jobs=2), tmp_path / "ray"
    )
    assert _without_seconds(local["results"]) == _without_seconds(remote["results"])


def test_every_variant_teaches_the_same_users():
    a = RunSpec("x", "driver", "IG weak", 3, 5)
    b = RunSpec("x", "driver", "VR strict", 3, 5)
    c = RunSpec("x", "driver", "IG weak", 4, 5)
    state = lambda spec: [s.generate_state(2).tolist() for s in spec.seeds(7)]  # noqa: E731
    assert state(a) == state(b) and state(a) != state(c)


def test_stopping_rule_helpers():
    m = np.array([0.0, 0.3, 0.6, 0.80, 0.81, 0.815, 0.9])
    o = np.array([np.nan, 1.0, 0.8, 0.6, 0.5, 0.4, 0.3])
    assert tuned_epsilon(m, o) == pytest.approx(0.4)  # m3, m4, m5 lie within 0.02
    assert stopping_query(o, 0.55) == 3  # objective 0.5 at query 4 is below 0.55
    assert stopping_query(o, 0.0) == 6


@pytest.mark.parametrize("acquisition", ["volume", "information"])
def test_no_run_asks_a_query_twice_even_when_the_set_is_small(tmp_path, acquisition):
    from dempref.experiments.common import teach

    settings = replace(tiny(tmp_path, "ig-vs-vr"), query_set_size=30)
    spec = RunSpec("x", "lds", "v", 0, 25, ())
    rows = teach(spec, settings, acquisition=acquisition, query="strict").rows
    asked = [r["query_index"] for r in rows[1:]]
    assert len(asked) == 25 and len(set(asked)) == 25


def test_the_two_orders_agree_exactly_before_any_query(tmp_path):
    # Common random numbers: "demo after queries" evaluates a belief sampled from the seed of
    # the "demo first" learner, so query 0 (the demonstration alone) is identical.
    from dempref.experiments import order
    from dempref.experiments.common import teach

    settings = tiny(tmp_path, "order")
    options = order.variants()
    rows = {}
    for variant in (order.FIRST, order.AFTER):
        spec = RunSpec("order", "lds", variant, 1, 3, ())
        rows[variant] = teach(spec, settings, **options[variant]).rows
    first, after = rows[order.FIRST], rows[order.AFTER]
    assert first[0]["alignment"] == after[0]["alignment"]
    assert [r["alignment"] for r in first[1:]] != [r["alignment"] for r in after[1:]]


GP_TAKES = {"ig-vs-vr", "about-equal", "calibration", "stopping-constant", "app-cost"}
"""The experiments all of whose variants a GP reward can take."""


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_a_gp_sweep_runs_or_is_refused_before_anything_runs(tmp_path, name):
    from dempref.errors import InputError

    out = tmp_path / name
    settings = replace(tiny(tmp_path, name, reward="gp"), runs=1, queries=2)
    if name not in GP_TAKES:
        with pytest.raises(InputError, match="--reward linear"):
            run_experiment(name, settings, out)
        assert not out.exists()  # refused before the first run
        return
    run_experiment(name, settings, out)
    rows = read_rows(out / "results.csv")
    values = np.array([float(r["alignment"]) for r in rows])
    assert np.all(np.abs(values) <= 1.0) and len(set(values.round(9))) > 1
    assert "a Gaussian process" in (out / "report.md").read_text()


def test_a_gp_sweep_reports_the_alignment_of_the_gp_learners_linear_fits(tmp_path):
    from dempref.core.metrics import alignment, linear_fits
    from dempref.experiments.common import query_set_for, teach
    from dempref.learner import FIT_SIZE, NORMALIZER_SEED
    from dempref.learner_spec import LearnerSpec

    settings = tiny(tmp_path, "ig-vs-vr", reward="gp")
    spec = RunSpec("ig-vs-vr", "lds", "IG weak", 0, 2, (("query", "weak"),))
    taught = teach(spec, settings, query="weak")
    assert taught.samples.weights.shape == (20, LearnerSpec(reward="gp").gp_features)
    # By hand: the final samples of v, their rewards over the fit trajectories, the fits.
    query_set = query_set_for("lds", settings)
    bound = LearnerSpec(reward="gp").reward_model().bind(query_set)
    trajectories = query_set.reference_trajectories(FIT_SIZE, rng=NORMALIZER_SEED)
    fits = linear_fits(bound.rewards(taught.samples, trajectories), trajectories)
    expected = alignment(taught.user.person.weights, fits)
    assert taught.rows[-1]["alignment"] == pytest.approx(expected, abs=1e-12)
