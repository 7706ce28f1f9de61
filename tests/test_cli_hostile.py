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
    code, _, err = run(["simulate", "--features", str(path), "--queries", "1", "--quiet"])
    assert_one_line_error(code, err)
    assert "bad.npz" in err


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--features", EXAMPLE, "--seed", "-1"],
        ["simulate", "--features", EXAMPLE, "--queries", "abc"],
        ["simulate", "--features", EXAMPLE, "--queries", "1000000000"],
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
        ["simulate", "--features", str(path), "--queries", "1", "--samples", "4", "--quiet"]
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
    code, _, err = run(["simulate", "--features", str(path), "--queries", "1", "--quiet"])
    assert_one_line_error(code, err)
    assert "Rescale" in err
