"""The spec's fields as the front ends present them (dempref.learner_fields): one row per
field, flags made from the rows, former flags that still work and say so."""

import argparse
import contextlib
import dataclasses
import io
import math

import pytest

from dempref.cli import build_parser, main
from dempref.cli._names import CHOICES
from dempref.cli._spec_flags import add_spec_arguments, as_flags, spec_from_args, spec_settings
from dempref.errors import InputError
from dempref.learner_fields import FIELD_INFO, GROUPS, Alias, FieldInfo, flag_of
from dempref.learner_spec import CONSTRAINTS, LearnerSpec
from dempref.ranges import RANGES

EXAMPLE = "examples/synthetic.npz"
SPEC_FIELDS = [f.name for f in dataclasses.fields(LearnerSpec)]


def command(name):
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


def parse(argv):
    """``(namespace, stderr)`` of parsing ``argv`` (no command runs)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        args = build_parser().parse_args(argv)
    return args, err.getvalue()


def test_every_field_of_the_spec_has_one_row_in_its_order():
    assert list(FIELD_INFO) == SPEC_FIELDS
    assert set(CONSTRAINTS) == set(FIELD_INFO)
    assert all(info.group in GROUPS for info in FIELD_INFO.values())


def test_the_help_states_the_specs_defaults():
    spec = LearnerSpec()
    for name, info in FIELD_INFO.items():
        value = getattr(spec, name)
        if isinstance(value, bool):
            assert info.default == ("on" if value else "off"), name
        elif isinstance(value, int | float):
            assert info.default == f"{value:g}", name
        elif isinstance(value, str):
            assert info.default == value, name
        elif value == ():
            assert info.default == "none", name


def test_what_a_flag_accepts_the_spec_accepts():
    """The ends of a field's CLI range, and every name its choices list, are values the
    spec's own constraint takes (the CLI may be narrower, never wider)."""
    for name, info in FIELD_INFO.items():
        check = CONSTRAINTS[name].check
        if info.range is not None:
            entry = RANGES[info.range]
            assert check(int(entry.high) if entry.integer else float(entry.high)), name
            low = entry.low + (1 if entry.integer else 1e-9) if entry.above else entry.low
            assert check(int(low) if entry.integer else float(low)), name
            assert math.isfinite(entry.high)
        if info.choices is not None:
            options = tuple(CHOICES[info.choices])
            assert options, name
            for option in options:
                assert check((option,) if info.many else option), (name, option)


def test_every_spec_field_has_a_flag_in_simulate_help():
    text = command("simulate").format_help()
    for name in SPEC_FIELDS:
        assert f"{flag_of(name)} " in text or f"{flag_of(name)}," in text, name


def test_a_field_added_to_the_table_appears_in_the_commands_help(monkeypatch):
    row = FieldInfo("how loudly the learner hums", "sampler", "0", metavar="H", range="samples")
    monkeypatch.setitem(FIELD_INFO, "hum_volume", row)
    for name in ("simulate", "learn"):  # learn takes the sampler's fields
        text = command(name).format_help()
        assert "--hum-volume H" in text and "how loudly the learner hums (default 0)" in text
    args, _ = parse(["simulate", "--features", EXAMPLE, "--hum-volume", "7"])
    assert spec_settings(args) == {"hum_volume": 7}


def test_a_table_given_to_the_generator_makes_its_flags():
    table = {
        **FIELD_INFO,
        "gp_jitter": FieldInfo("the GP's jitter", "reward", "0", range="gp_linear"),
        "mode": FieldInfo("a mode", "extra", "fast", choices="costs", aliases=(Alias("--m"),)),
    }
    parser = argparse.ArgumentParser()
    offered = add_spec_arguments(parser, groups=("reward", "extra"), fields=table)
    assert offered[-2:] == ["gp_jitter", "mode"] and "beta" not in offered
    help_text = parser.format_help()
    assert "--gp-jitter GP_JITTER" in help_text and "extra:" in help_text
    args = parser.parse_args(["--gp-jitter", "0.5", "--mode", "interpretability"])
    assert spec_settings(args) == {"gp_jitter": 0.5, "mode": "interpretability"}


def test_flags_left_out_build_the_default_spec():
    args, err = parse(["simulate", "--features", EXAMPLE])
    assert spec_from_args(args) == LearnerSpec() and err == ""
    args, _ = parse(["learn", "--data", "x.jsonl"])
    assert spec_from_args(args) == LearnerSpec()


def test_every_flag_reaches_its_field():
    argv = ["simulate", "--features", EXAMPLE, "--choice", "strict", "--beta", "2",
            "--acquisition", "volume", "--cost", "0.2", "--cost-kind", "interpretability",
            "--cost-scale", "3", "--demo-likelihood", "normalized", "--beta-demo", "4",
            "--demo-normalizer-size", "50", "--learn", "beta", "--beta-max", "7",
            "--samples", "60", "--chains", "6", "--burn-in", "5", "--thin", "2",
            "--proposal-scale", "0.3", "--no-adapt", "--no-exclude-asked", "--batch-size", "2",
            "--batch-method", "dpp"]  # fmt: skip
    spec = spec_from_args(parse(argv)[0])
    assert spec == LearnerSpec(
        choice="strict", beta=2.0, acquisition="volume", cost=0.2,
        cost_kind="interpretability", cost_scale=3.0, demo_likelihood="normalized",
        beta_demo=4.0, demo_normalizer_size=50, learn=("beta",), beta_max=7.0, n_samples=60,
        n_chains=6, burn_in=5, thin=2, proposal_scale=0.3, adapt=False, exclude_asked=False,
        batch_size=2, batch_method="dpp",
    )  # fmt: skip


@pytest.mark.parametrize(
    "old, new",
    [
        (["simulate", "--query", "strict"], ["simulate", "--choice", "strict"]),
        (["simulate", "--learn-delta"], ["simulate", "--learn", "delta"]),
        (["simulate", "--queries", "3"], ["simulate", "--max-queries", "3"]),
        (["learn", "--query", "rank"], ["learn", "--choice", "rank"]),
        (["experiment", "--queries", "3"], ["experiment", "--max-queries", "3"]),
        (["ask", "--query", "strict"], ["ask", "--choice", "strict"]),
        (["ask", "--queries", "500"], ["ask", "--query-set-size", "500"]),
        (["serve", "--queries", "500"], ["serve", "--query-set-size", "500"]),
    ],
)
def test_a_former_flag_works_and_names_its_replacement_once(old, new):
    tail = {"simulate": ["--features", EXAMPLE], "learn": ["--data", "x"],
            "experiment": ["demos", "--out", "out"], "ask": [], "serve": []}[old[0]]  # fmt: skip
    found, err = parse([*old, *tail])
    wanted, quiet = parse([*new, *tail])
    assert vars(found) == vars(wanted) and quiet == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert f"warning: {old[1]} is deprecated" in lines[0] and f"use {' '.join(new[1:2])}" in err


def test_former_flags_are_not_in_help():
    text = command("simulate").format_help()
    assert "--query " not in text and "--queries" not in text and "--learn-delta" not in text


def test_a_former_flag_of_a_list_adds_its_value():
    args, _ = parse(["simulate", "--features", EXAMPLE, "--learn", "beta", "--learn-delta"])
    assert spec_settings(args)["learn"] == ("beta", "delta")


def run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code
    return code, err.getvalue().strip()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--chains", "0"], "argument --chains: must be an integer in [1, 100000]"),
        (["--proposal-scale", "0"], "argument --proposal-scale: must be a number in (0, 1e+06]"),
        (["--learn", "gamma"], "argument --learn: expected comma-separated names among 'delta'"),
        (["--choice", "loud"], "argument --choice: invalid choice: 'loud'"),
        (["--adapt", "no"], "unrecognized arguments: no"),
        (["--samples", "10", "--chains", "3"], "--samples must be a multiple of --chains"),
        (["--cost-scale", "2"], "set --cost-kind interpretability or drop --cost-scale"),
        (["--choice", "strict", "--learn", "delta"], "use --choice weak or drop 'delta'"),
    ],
)  # fmt: skip
def test_a_bad_value_is_one_line_naming_the_flag_and_what_it_accepts(argv, message):
    code, err = run(["simulate", "--features", EXAMPLE, "--quiet", *argv])
    assert code == 2 and len(err.splitlines()) == 1 and message in err, err


def test_the_specs_messages_are_worded_as_flags():
    with pytest.raises(InputError) as caught:
        LearnerSpec(gp_features=50)
    assert as_flags(str(caught.value)).endswith("set --reward gp or drop them.")
    assert as_flags("`n_chains` and n_samples=40") == "--chains and --samples 40"
    assert as_flags("beta_demo_max=2 beta=1") == "--beta-demo-max 2 --beta 1"


def former_flags(name):
    return [a.option_strings[0] for a in command(name)._actions if a.help == argparse.SUPPRESS]


def test_no_page_shows_a_former_flag():
    """Every `dempref simulate|learn|experiment|ask ...` the README and the docs show uses
    the current flags (the one table naming the former ones aside)."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    pages = [root / "README.md", *sorted((root / "docs").glob("*.md"))]
    seen = 0
    for page in pages:
        text = page.read_text()
        for match in re.finditer(r"dempref (simulate|learn|experiment|ask)(?=\s)[^`]*", text):
            seen += 1
            for flag in former_flags(match.group(1)):
                found = re.search(rf"{re.escape(flag)}(?![\w-])", match.group(0))
                assert found is None, f"{page.name}: {match.group(0)[:80]!r} uses {flag}"
    assert seen >= 10
    assert set(former_flags("simulate")) == {"--query", "--queries", "--learn-delta"}
