"""Hostile input to the command line: every case ends with one line on stderr and exit 2,
before any long run starts, never with a traceback."""

import contextlib
import io
import json
import os
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from dempref.cli import main
from hostile import hostile_jsonl, hostile_npz

EXAMPLE = "examples/synthetic.npz"


def run(argv):
    """``(exit code, stdout, stderr)`` of ``dempref argv`` run in this process."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        with warnings.catch_warnings(record=True) as caught:  # as a terminal would show them
            warnings.simplefilter("always")
            try:
                code = main(argv)
            except SystemExit as exc:  # argparse
                code = exc.code
    shown = "".join(f"{w.category.__name__}: {w.message}\n" for w in caught)
    return code, out.getvalue(), shown + err.getvalue()


def assert_one_line_error(code, err):
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "error" in lines[0] and "Traceback" not in err


def _npy(path):
    np.save(path, np.ones((4, 3)))
    os.replace(str(path) + ".npy", path)


def _pickled(path):
    np.savez(path, features=np.array([{"x": 1}] * 4, dtype=object))


def _corrupt(path):
    np.savez_compressed(path, features=np.random.default_rng(0).normal(size=(400, 3)))
    data = bytearray(path.read_bytes())
    for i in range(100, 140):
        data[i] ^= 0x5A
    path.write_bytes(bytes(data))


def _truncated(path):
    data = open(EXAMPLE, "rb").read()
    path.write_bytes(data[: len(data) // 2])


@pytest.mark.parametrize(
    "make",
    [lambda p: p.write_bytes(b""), _npy, _pickled, _corrupt, _truncated],
    ids=["empty", "npy", "pickled", "corrupt", "truncated"],
)
def test_simulate_refuses_a_bad_features_file_in_one_line(tmp_path, make):
    path = tmp_path / "bad.npz"
    make(path)
    code, _, err = run(["simulate", "--features", str(path), "--max-queries", "1", "--quiet"])
    assert_one_line_error(code, err)
    assert "bad.npz" in err


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--features", EXAMPLE, "--seed", "-1"],
        ["simulate", "--features", EXAMPLE, "--max-queries", "abc"],
        ["simulate", "--features", EXAMPLE, "--max-queries", "1000000000"],
        ["learn", "--data", "DATA", "--samples", "0"],
        ["learn", "--data", "DATA", "--seed", "-3"],
    ],
    ids=["seed", "not-int", "too-many-queries", "samples", "learn-seed"],
)
def test_bad_numbers_are_one_line(tmp_path, argv, dataset_file):
    argv = [str(dataset_file) if a == "DATA" else a for a in argv]
    code, out, err = run([*argv, "--quiet"] if argv[0] == "simulate" else argv)
    assert_one_line_error(code, err)
    assert out == ""


@pytest.mark.parametrize("target", ["directory", "unwritable", "under-a-file"])
@pytest.mark.parametrize("option", ["--json", "--data-out"])
def test_simulate_checks_its_outputs_before_it_runs(tmp_path, monkeypatch, target, option):
    import dempref.simulation as simulation  # the command imports it when it runs

    monkeypatch.setattr(simulation, "simulate_iter", lambda *a, **k: pytest.fail("ran"))
    if target == "directory":
        path = tmp_path
    elif target == "under-a-file":
        (tmp_path / "file").write_text("x")
        path = tmp_path / "file" / "out.json"
    else:  # not even root creates folders in /proc
        path = "/proc/dempref-test/out.json"
    code, out, err = run(["simulate", "--features", EXAMPLE, option, str(path), "--quiet"])
    assert_one_line_error(code, err)
    assert option in err and out == ""


def test_learn_checks_its_output_before_it_samples(tmp_path, dataset_file):
    code, out, err = run(["learn", "--data", str(dataset_file), "--json", str(tmp_path)])
    assert_one_line_error(code, err)
    assert "--json" in err and out == ""


@pytest.mark.parametrize(
    "content",
    [b"[" * 100_000 + b"]" * 100_000, b"\x00\x01\x02binary\xff" * 20, b'{"format": "\xff\xfe"}\n'],
    ids=["deeply-nested", "binary", "not-utf8"],
)
def test_learn_refuses_unreadable_data_in_one_line(tmp_path, content):
    path = tmp_path / "data.jsonl"
    path.write_bytes(content)
    code, _, err = run(["learn", "--data", str(path)])
    assert_one_line_error(code, err)
    assert "data.jsonl" in err


@pytest.fixture
def dataset_file(tmp_path):
    path = tmp_path / "data.jsonl"
    header = {"format": "dempref-dataset", "version": 1, "d": 2, "choice": {"name": "strict"}}
    record = {"kind": "query", "options": [[0.1, 0.2], [0.3, -0.1]], "answer": 0}
    path.write_text(json.dumps(header) + "\n" + json.dumps(record) + "\n")
    return path


FUZZ = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@FUZZ
@given(content=hostile_npz())
def test_simulate_on_hostile_archives_runs_or_says_why_in_one_line(tmp_path, content):
    path = tmp_path / "hostile.npz"
    path.write_bytes(content)
    code, _, err = run(
        ["simulate", "--features", str(path), "--max-queries", "1", "--samples", "4", "--quiet"]
    )
    if code != 0:
        assert_one_line_error(code, err)
    else:  # a run that went through computed no NaN or overflow on the way
        assert "Warning" not in err, err


@FUZZ
@given(content=hostile_jsonl())
def test_learn_on_hostile_datasets_runs_or_says_why_in_one_line(tmp_path, content):
    path = tmp_path / "hostile.jsonl"
    path.write_bytes(content)
    code, _, err = run(["learn", "--data", str(path), "--samples", "4"])
    if code != 0:
        assert_one_line_error(code, err)
    else:
        assert "Warning" not in err, err


@pytest.mark.parametrize("kind", ["demonstration", "query"])
def test_learn_refuses_features_whose_products_overflow(tmp_path, kind):
    """1e308 is finite, but differences of such features overflow to NaN likelihoods."""
    header = {"format": "dempref-dataset", "version": 1, "d": 2, "choice": {"name": "strict"}}
    record = (
        {"kind": "demonstration", "features": [1e308, -1e308]}
        if kind == "demonstration"
        else {"kind": "query", "options": [[1e308, 0.2], [-1e308, -0.1]], "answer": 0}
    )
    path = tmp_path / "data.jsonl"
    path.write_text(json.dumps(header) + "\n" + json.dumps(record) + "\n")
    code, _, err = run(["learn", "--data", str(path)])
    assert_one_line_error(code, err)
    assert "rescale" in err.lower()


def test_simulate_refuses_features_whose_products_overflow(tmp_path):
    path = tmp_path / "huge.npz"
    np.savez(path, features=np.array([[1e308, 0.0], [-1e308, 1.0], [0.0, 0.0]]))
    code, _, err = run(["simulate", "--features", str(path), "--max-queries", "1", "--quiet"])
    assert_one_line_error(code, err)
    assert "Rescale" in err


# ----- every case of the second hostile round: exit 2, one line naming the flag ---------------
def _dataset_with(tmp_path, text):
    path = tmp_path / "data.jsonl"
    header = {"format": "dempref-dataset", "version": 1, "d": 2, "choice": {"name": "strict"}}
    path.write_text(json.dumps(header) + "\n" + text + "\n")
    return path


def _not_sqlite(tmp_path):
    path = tmp_path / "notes.sqlite"
    path.write_text("these are notes, not a database\n")
    return path


def _a_file(tmp_path):
    path = tmp_path / "a-file"
    path.write_text("x")
    return path


HOSTILE_FLAGS = {
    "simulate --beta 1e308": (["simulate", "--features", EXAMPLE, "--beta", "1e308"], "--beta"),
    "simulate --true-weights 1e308": (
        ["simulate", "--features", EXAMPLE, "--true-weights", "1e308,1,1"],
        "--true-weights",
    ),
    "learn 10**400": (
        lambda t: [
            "learn",
            "--data",
            str(
                _dataset_with(
                    t,
                    '{"kind": "query", "options": [[1' + "0" * 400 + ", 0.2], [0.3, -0.1]], "
                    '"answer": 0}',
                )
            ),
        ],
        "`options`",
    ),
    "learn --normalized --demo-likelihood paper": (
        lambda t: ["learn", "--data", "DATA", "--normalized", "--demo-likelihood", "paper"],
        "--normalized",
    ),
    "sample-queries --work-dir FILE": (
        lambda t: [
            "sample-queries",
            "--domain",
            "lds",
            "-n",
            "10",
            "--out",
            str(t / "q.npz"),
            "--work-dir",
            str(_a_file(t)),
        ],
        "--work-dir",
    ),  # fmt: skip
    "sample-queries --address 127.0.0.1:1": (
        lambda t: [
            "sample-queries",
            "--domain",
            "lds",
            "-n",
            "10",
            "--out",
            str(t / "q.npz"),
            "--backend",
            "ray",
            "--address",
            "127.0.0.1:1",
        ],
        "--address",
    ),  # fmt: skip
    "render --fps -1": (
        ["render", "--domain", "lds", "--random", "0", "--out", "x.png", "--fps", "-1"],
        "--fps",
    ),  # fmt: skip
    "render --fps nan": (
        ["render", "--domain", "lds", "--random", "0", "--out", "x.png", "--fps", "nan"],
        "--fps",
    ),  # fmt: skip
    "render --fps 0": (
        ["render", "--domain", "lds", "--random", "0", "--out", "x.png", "--fps", "0"],
        "--fps",
    ),  # fmt: skip
    "bench --queries -1": (["bench", "--queries", "-1"], "--queries"),
    "bench --queries 0": (["bench", "--queries", "0"], "--queries"),
    "ask --db DIR": (lambda t: ["ask", "--db", str(t), "--no-open"], "--db"),
    "ask --db not-sqlite": (lambda t: ["ask", "--db", str(_not_sqlite(t)), "--no-open"], "--db"),
    "serve --port -1": (["serve", "--port", "-1"], "--port"),
    "serve --port 70000": (["serve", "--port", "70000"], "--port"),
    "serve --db /proc/nonexistent/x": (["serve", "--db", "/proc/nonexistent/x"], "--db"),
    "serve --db DIR": (lambda t: ["serve", "--db", str(t)], "--db"),
    "serve --db not-sqlite": (lambda t: ["serve", "--db", str(_not_sqlite(t))], "--db"),
    "serve --cache-dir FILE": (
        lambda t: ["serve", "--db", str(t / "db.sqlite"), "--cache-dir", str(_a_file(t))],
        "--cache-dir",
    ),
    "simulate --data-out /dev/full": (
        ["simulate", "--features", EXAMPLE, "--max-queries", "1", "--data-out", "/dev/full"],
        "--data-out",
    ),
    "simulate --json /proc/self/fd/1 (a pipe)": (
        lambda t: [
            "simulate",
            "--features",
            EXAMPLE,
            "--max-queries",
            "1",
            "--json",
            f"/proc/self/fd/{_pipe_fd()}",
        ],
        "--json",
    ),  # fmt: skip
}

_PIPES = []


def _pipe_fd():
    read, write = os.pipe()
    _PIPES.extend((read, write))
    return write


@pytest.mark.parametrize("case", sorted(HOSTILE_FLAGS))
def test_each_hostile_flag_of_the_second_round_is_one_line_naming_the_flag(
    tmp_path, monkeypatch, dataset_file, case
):
    import dempref.simulation as simulation

    monkeypatch.chdir(tmp_path)
    # The command imports the simulation when it runs: patch it where it lives.
    monkeypatch.setattr(simulation, "simulate_iter", lambda *a, **k: pytest.fail("it ran"))
    argv, flag = HOSTILE_FLAGS[case]
    argv = argv(tmp_path) if callable(argv) else list(argv)
    argv = [str(dataset_file) if a == "DATA" else a for a in argv]
    if argv[0] == "simulate":
        argv.append("--quiet")
    example = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", EXAMPLE)
    argv = [example if a == EXAMPLE else a for a in argv]  # the test runs in tmp_path
    try:
        code, out, err = run(argv)
    finally:
        while _PIPES:
            os.close(_PIPES.pop())
    assert_one_line_error(code, err)
    assert flag in err, err
    assert out == ""


def test_a_ray_cluster_that_refuses_the_connection_is_one_line(tmp_path, monkeypatch):
    """Something answers at the address, but Ray refuses (a wrong token: AuthenticationError)."""
    import socket

    ray = pytest.importorskip("ray")
    import dempref.queries.generation as generation

    def refuse(*args, **kwargs):
        raise ray.exceptions.AuthenticationError("Authentication failed: the token is wrong")
        yield  # a generator, as iter_generation is

    monkeypatch.setattr(generation, "iter_generation", refuse)
    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen()
        address = f"127.0.0.1:{listener.getsockname()[1]}"
        code, _, err = run(["sample-queries", "--domain", "lds", "-n", "10", "--out",
                            str(tmp_path / "q.npz"), "--backend", "ray", "--address", address,
                            "--quiet"])  # fmt: skip
    assert_one_line_error(code, err)
    assert "--address" in err and "AuthenticationError" in err


def test_a_full_disk_under_json_is_one_line_and_the_old_file_stays(small_disk):
    from hostile import fill_disk

    out = small_disk / "result.json"
    out.write_text("old result")
    fill_disk(small_disk)
    code, _, err = run(["simulate", "--features", EXAMPLE, "--max-queries", "2", "--samples", "8",
                        "--json", str(out), "--quiet"])  # fmt: skip
    assert_one_line_error(code, err)
    assert "No space left on device" in err and out.read_text() == "old result"


def test_a_symlink_given_to_json_is_written_through(tmp_path):
    target = tmp_path / "results" / "run.json"
    target.parent.mkdir()
    target.write_text("{}")
    link = tmp_path / "latest.json"
    link.symlink_to(target)
    code, _, err = run(["simulate", "--features", EXAMPLE, "--max-queries", "1", "--samples", "8",
                        "--json", str(link), "--quiet"])  # fmt: skip
    assert code == 0, err
    assert link.is_symlink() and json.loads(target.read_text())["queries_asked"] == 1


def test_every_numeric_flag_takes_a_declared_range():
    """No flag of any subcommand parses a bare int or float: each names a row of RANGES (a
    flag added later with type=int fails here)."""
    import argparse

    from dempref.cli import build_parser
    from dempref.cli._common import float_list, nonnegative_int, positive_int
    from dempref.ranges import RANGES

    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    seen = 0
    for command, sub in commands.choices.items():
        for action in sub._actions:
            if action.type is None:
                continue
            assert action.type not in (int, float, positive_int, nonnegative_int, float_list), (
                command,
                action.option_strings,
            )
            name = getattr(action.type, "range_name", None)
            if name is not None:
                assert name in RANGES
                seen += 1
    assert seen >= 50


@pytest.mark.parametrize(
    "name, inside, outside",
    [
        ("beta", ["0", "5", "1e6"], ["-0.1", "1e6.1", "1e308", "nan", "inf", "x"]),
        ("fps", ["0.5", "240"], ["0", "-1", "241", "nan"]),
        ("port", ["1", "65535"], ["0", "-1", "65536", "80.5"]),
        ("seed", ["0", str(2**63 - 1)], ["-1", str(2**63), "1.5"]),
        ("queries", ["0", "10000"], ["-1", "10001", "1000000000"]),
    ],
)
def test_a_range_takes_its_bounds_and_refuses_beyond_them(name, inside, outside):
    import argparse

    from dempref.ranges import ranged

    parse = ranged(name)
    for text in inside:
        parse(text)
    for text in outside:
        with pytest.raises(argparse.ArgumentTypeError, match="must be"):
            parse(text)


def test_the_docs_list_every_range_as_declared():
    """The table of ranges in docs/reliability.md is the table RANGES makes (flags included)."""
    from pathlib import Path

    from dempref.cli._ranges_table import ranges_table

    page = (Path(__file__).resolve().parents[1] / "docs" / "reliability.md").read_text()
    assert ranges_table() in page
