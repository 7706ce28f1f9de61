"""`dempref learn` on what `dempref simulate --data-out` writes, as docs/quickstart.md shows it."""

import json
from pathlib import Path

import pytest

from dempref.cli import main

EXAMPLE = str(Path(__file__).resolve().parent.parent / "examples" / "synthetic.npz")


@pytest.fixture(scope="module")
def weak_run(tmp_path_factory):
    """A default simulate run's data: weak answers, About Equal among them, no demonstration."""
    path = tmp_path_factory.mktemp("learn") / "run.jsonl"
    code = main(
        [
            "simulate",
            "--features",
            EXAMPLE,
            "--max-queries",
            "12",
            "--data-out",
            str(path),
            "--quiet",
        ]
    )
    assert code == 0
    return path


def test_a_default_simulate_run_relearns_with_the_readme_command(weak_run, tmp_path, capsys):
    out = tmp_path / "learned.json"
    code = main(["learn", "--data", str(weak_run), "--samples", "200", "--json", str(out)])
    assert code == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    assert "weak answers" in printed and "alignment:" in printed
    learned = json.loads(out.read_text())
    assert learned["n_answers"] == 12 and len(learned["samples"]) == 200


def test_burn_in_and_thin_reach_the_sampler(weak_run, tmp_path):
    def samples(*options):
        out = tmp_path / f"{'-'.join(options) or 'default'}.json"
        argv = ["learn", "--data", str(weak_run), "--samples", "50", "--json", str(out)]
        assert main([*argv, *options]) == 0
        return json.loads(out.read_text())["samples"]

    default = samples()
    assert samples("--thin", "10", "--burn-in", "300") == default  # the linear defaults
    assert samples("--thin", "3") != default
    assert samples("--burn-in", "0") != default


@pytest.mark.parametrize("flag", ["--thin", "--burn-in"])
def test_bad_sampler_settings_are_one_line(weak_run, capsys, flag):
    assert main(["learn", "--data", str(weak_run), flag, "-1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and flag in err


def test_a_low_effective_sample_size_names_the_options_that_fix_it(weak_run, capsys):
    main(["learn", "--data", str(weak_run), "--samples", "400", "--thin", "1", "--burn-in", "0"])
    warnings = [line for line in capsys.readouterr().out.splitlines() if "warning" in line]
    assert warnings and all("--thin" in w and "--burn-in" in w for w in warnings)
    assert not any("`thin`" in w for w in warnings)


def test_strict_on_weak_answers_says_why(weak_run, capsys):
    assert main(["learn", "--data", str(weak_run), "--choice", "strict"]) == 2
    err = capsys.readouterr().err
    assert "'weak' queries" in err and "--choice strict" in err


def test_the_gp_sampler_note_says_what_its_number_means(weak_run, capsys):
    code = main(["learn", "--data", str(weak_run), "--reward", "gp", "--gp-features", "50"])
    assert code == 0
    notes = [line for line in capsys.readouterr().out.splitlines() if line.startswith("note:")]
    assert len(notes) == 1
    assert "likelihood evaluations per slice step" in notes[0]
    assert "elliptical slice sampler" in notes[0] and "not an error" in notes[0]


def test_a_file_with_a_learned_beta_demo_relearns_under_the_papers_term(tmp_path, capsys):
    """A default run records beta_D 'learned' (the inclusive term's default); asking for
    the paper's term, which cannot learn beta_D, gives that term's own default instead of an
    error, and an explicit --beta-demo still wins."""
    data = tmp_path / "demo.jsonl"
    argv = ["simulate", "--features", EXAMPLE, "--max-queries", "4", "--demos", "1"]
    assert main([*argv, "--data-out", str(data), "--quiet"]) == 0
    assert json.loads(data.read_text().splitlines()[0])["beta_demo"] == "learned"
    capsys.readouterr()
    learned = {}
    for name, extra in (("default", []), ("fixed", ["--beta-demo", "0.5"])):
        out = tmp_path / f"{name}.json"
        code = main(["learn", "--data", str(data), "--demo-likelihood", "paper",
                     "--samples", "40", "--json", str(out), *extra])  # fmt: skip
        assert code == 0, capsys.readouterr().err
        learned[name] = json.loads(out.read_text())["samples"]
    assert learned["default"] != learned["fixed"]  # the flag reaches the belief
