"""Named protocols: what each fixes, what a command line may still change, and their reports."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from dempref.errors import InputError
from dempref.experiments import EXPERIMENTS, get
from dempref.experiments.base import plan
from dempref.experiments.common import check_variant
from dempref.experiments.protocols import MODEL_FIELDS, Protocol, Scale, protocols_of
from dempref.experiments.spec import PROTOCOLS, Settings

DECLARED = [(name, protocol) for name in EXPERIMENTS for protocol in protocols_of(get(name))]


def test_every_experiment_of_the_paper_declares_the_three_protocols():
    paper = set(EXPERIMENTS) - {"calibration", "nonlinear", "demo-term", "app-cost"}  # ours
    for name in paper:
        assert set(protocols_of(get(name))) == set(PROTOCOLS), name


@pytest.mark.parametrize("name, protocol", DECLARED)
def test_each_runnable_protocol_states_its_sources_and_makes_valid_learners(name, protocol):
    module = get(name)
    chosen = protocols_of(module)[protocol]
    if chosen.unavailable or chosen.same_as:
        assert chosen.same_as in (None, *protocols_of(module))
        text = chosen.markdown()
        assert (chosen.unavailable or chosen.same_as) in text
        return
    assert chosen.table and all(s.source and s.value for s in chosen.table)
    settings = chosen.apply(Settings(domains=(module.DOMAINS[0],)))
    assert settings.protocol == protocol
    specs = plan(module, settings)
    assert specs
    for spec in {(s.variant, s.options): s for s in specs}.values():
        check_variant(settings, spec.variant, spec.option_dict)


def test_a_protocol_fixes_the_model_and_leaves_the_scale_to_the_command_line():
    protocol = Protocol(
        "authors",
        "a test protocol",
        settings={"user_beta": math.inf, "beta": 5.0},
        scale=Scale(runs=8, queries=50, query_set_size=1000, paper_runs=9),
    )
    base = Settings(runs=3, query_set_size=77)
    applied = protocol.apply(base)
    assert (applied.user_beta, applied.beta, applied.runs, applied.queries) == (
        math.inf,
        5.0,
        8,
        50,
    )
    kept = protocol.apply(base, explicit=frozenset({"runs", "query_set_size"}))
    assert (kept.runs, kept.query_set_size) == (3, 77)
    assert protocol.apply(base, paper_scale=True).runs == 9
    with pytest.raises(InputError, match="fixes beta"):
        protocol.apply(base, explicit=frozenset({"beta"}))
    with pytest.raises(InputError, match="unknown settings"):
        Protocol("paper", "x", settings={"runs": 3})
    assert set(MODEL_FIELDS) >= {"beta", "user_beta", "beta_demo", "demo_likelihood"}


def test_an_unavailable_protocol_is_refused_and_says_why():
    protocol = Protocol("authors", "x", unavailable="no code holds it.")
    with pytest.raises(InputError, match="no code holds it"):
        protocol.apply(Settings())


def dempref(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "dempref", *args], capture_output=True, text=True, cwd=cwd
    )


def test_the_command_line_runs_a_protocol_into_its_folder_and_writes_the_others_reasons(tmp_path):
    out = tmp_path / "order"
    done = dempref(
        "experiment", "order", "--out", str(out), "--runs", "2", "--max-queries", "2",
        "--query-set-size", "300", "--domains", "lds", "--jobs", "1", "--quiet",
        cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "order (authors): not run on its own" in done.stdout
    authors = (out / "authors" / "report.md").read_text()
    assert "neither of the authors' repositories contains this experiment" in authors
    for protocol in ("paper", "ours"):
        report = (out / protocol / "report.md").read_text()
        assert report.startswith(f"# Order of information sources (H8): the `{protocol}`")
        assert "| setting | value | source |" in report
        summary = json.loads((out / protocol / "summary.json").read_text())
        assert summary["protocol"] == protocol and summary["settings"]["runs"] == 2
    paper = json.loads((out / "paper" / "summary.json").read_text())["settings"]
    assert (paper["beta_demo"], paper["demo_likelihood"]) == (0.2, "paper")


def test_the_command_line_refuses_a_model_flag_with_a_named_protocol(tmp_path):
    done = dempref(
        "experiment", "order", "--out", str(tmp_path / "x"), "--protocol", "paper",
        "--beta", "5", cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 2
    assert "--protocol paper fixes the model; drop --beta" in done.stderr
    assert "Traceback" not in done.stderr


def test_user_beta_inf_reaches_the_simulated_user(tmp_path):
    out = tmp_path / "run.json"
    synthetic = Path(__file__).resolve().parents[2] / "examples" / "synthetic.npz"
    done = dempref(
        "simulate", "--features", str(synthetic), "--choice", "strict", "--user-beta", "inf",
        "--max-queries", "12", "--samples", "20", "--quiet", "--json", str(out), cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert json.loads(out.read_text())["wrong_answers"] == 0
    bad = dempref("simulate", "--features", str(synthetic), "--user-beta", "-1", cwd=tmp_path)
    assert bad.returncode == 2 and "--user-beta" in bad.stderr and "inf" in bad.stderr


def test_the_protocols_index_says_where_each_protocols_queries_came_from(tmp_path):
    import json

    from dempref.experiments.claims import protocols_index

    def write(protocol, **settings):
        folder = tmp_path / "demos" / protocol
        folder.mkdir(parents=True)
        summary = {"title": "Demos", "settings": {"runs": 8, **settings}, "findings": []}
        (folder / "summary.json").write_text(json.dumps(summary))

    write("authors", query_set_size=500_000)  # its queries are the authors' generation
    write("paper", query_set_size=100_000, query_set_caps=[["fetch", 20_000]])
    write("ours", query_set_size=100_000, domains=["driver"])
    rows = {line.split(" | ")[1]: line for line in protocols_index(tmp_path).splitlines()[2:]}
    assert rows["authors"].endswith("| 8 users, the authors' query generation |")
    assert rows["paper"].endswith("| 8 users, 100,000-query sets (20,000 for fetch) |")
    assert rows["ours"].endswith("| 8 users, 100,000-query sets; only driver |")
