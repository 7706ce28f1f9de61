"""teach(): the experiments' rows are a view of the run driver's records."""

from dataclasses import replace

import numpy as np
import pytest

from dempref.experiments import order
from dempref.experiments.common import (
    learner_spec,
    make_user,
    query_set_for,
    run_seeds,
    teach,
)
from dempref.experiments.spec import RunSpec, Settings
from dempref.runs import SimulatedRun

VARIANTS = {
    "IG weak": {"acquisition": "information", "query": "weak"},
    "VR strict, 2 demos": {
        "acquisition": "volume",
        "query": "strict",
        "n_demos": 2,
        "demo_source": "best-in-set",
    },  # fmt: skip
    "drop About Equal": {"query": "weak", "drop_about_equal": True},
    "demo after": order.variants()[order.AFTER],
    "cost": {"query": "weak", "cost": 0.2},
}
RUN_OPTIONS = ("n_demos", "demo_source", "drop_about_equal", "demo_after")


@pytest.fixture(scope="module")
def settings(tmp_path_factory):
    return Settings(
        runs=2,
        queries=4,
        query_set_size=200,
        samples=20,
        domains=("lds",),
        jobs=1,
        cache_dir=tmp_path_factory.mktemp("cache"),
    )


@pytest.mark.parametrize("run", [0, 1])
@pytest.mark.parametrize("variant", VARIANTS)
def test_teach_writes_one_row_per_record_of_the_driver(settings, variant, run):
    options = VARIANTS[variant]
    spec = RunSpec("x", "lds", variant, run, 4, ())
    rows = teach(spec, settings, **options).rows

    learning = learner_spec(settings, **{k: v for k, v in options.items() if k not in RUN_OPTIONS})
    query_set = query_set_for("lds", settings)
    user = make_user(
        spec,
        settings,
        query_set,
        learning,
        n_demos=options.get("n_demos", 0),
        demo_source=options.get("demo_source", "optimize"),
    )
    driver = SimulatedRun(
        learning,
        query_set,
        user.person,
        seeds=run_seeds(spec, settings),
        demonstrations=user.demonstrations,
        order="demonstrations-after" if options.get("demo_after") else "demonstrations-first",
    )
    records = list(
        driver.iterate(
            max_queries=4, stopping=False, drop_about_equal=options.get("drop_about_equal", False)
        )
    )
    assert len(rows) == len(records) == 5  # no run stops early, cost or not
    assert [r["query"] for r in rows] == [r.number for r in records]
    assert [r["alignment"] for r in rows] == [r.alignment for r in records]
    assert [r["query_index"] for r in rows[1:]] == [r.query.index for r in records[1:]]
    assert [r["answer"] for r in rows[1:]] == [r.query.answer for r in records[1:]]
    assert [r["objective"] for r in rows[1:]] == [r.query.objective for r in records[1:]]
    assert [r["cost"] for r in rows[1:]] == [r.query.cost for r in records[1:]]
    assert [r["wrong"] for r in rows] == [int(r.wrong) for r in records]
    assert [r["about_equal"] for r in rows] == [int(r.about_equal) for r in records]
    assert rows[0]["query_index"] == rows[0]["answer"] == ""


def test_a_random_delta_run_records_the_true_delta_and_the_learned_mean(settings):
    spec = RunSpec("x", "lds", "v", 0, 3, ())
    taught = teach(
        spec, replace(settings, samples=20), query="weak", learn=("delta",),
        random_delta=(0.5, 2.0),
    )  # fmt: skip
    last = taught.rows[-1]
    assert last["true_delta"] == taught.user.person.choice.delta
    assert 0.5 <= last["true_delta"] <= 2.0
    assert last["delta_mean"] == pytest.approx(float(np.mean(taught.samples.delta)))
    assert "true_delta" not in taught.rows[0]
