"""Atomic writes and the cache directory."""

import os
import subprocess
import sys

import numpy as np
import pytest

from dempref.files import (
    atomic_write,
    atomic_write_text,
    cache_dir,
    temporary_path,
    writer_alive,
)


def test_atomic_write_replaces_the_file_whole(tmp_path):
    path = tmp_path / "out.json"
    path.write_text("old")
    assert atomic_write_text(path, "new") == path
    assert path.read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]  # no temporary file left


def test_a_failing_writer_leaves_the_old_file_and_no_temporary_file(tmp_path):
    path = tmp_path / "out.txt"
    path.write_text("old")

    def half_then_fail(tmp):
        tmp.write_text("half of the new")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(path, half_then_fail)
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_a_failing_writer_creates_no_file(tmp_path):
    def fail(tmp):
        tmp.write_bytes(b"partial")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(tmp_path / "new.npz", fail)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "name, save",
    [
        ("x.npy", lambda tmp, a: np.save(tmp, a)),
        ("x.npz", lambda tmp, a: np.savez(tmp, a=a)),
    ],
)
def test_numpy_writes_the_temporary_name_it_is_given(tmp_path, name, save):
    # np.save / np.savez add ".npy" / ".npz" to a name without it: the temporary
    # name must already end in it, or the rename would not find the file.
    array = np.arange(6.0).reshape(2, 3)
    path = atomic_write(tmp_path / name, lambda tmp: save(tmp, array))
    loaded = np.load(path)
    np.testing.assert_array_equal(loaded if name.endswith(".npy") else loaded["a"], array)
    assert [p.name for p in tmp_path.iterdir()] == [name]


def test_temporary_names_are_unique_hidden_and_keep_the_suffix(tmp_path):
    names = {temporary_path(tmp_path / "chunk-00001.npz").name for _ in range(50)}
    assert len(names) == 50
    for name in names:
        assert name.startswith(".chunk-00001.npz.") and name.endswith(".tmp.npz")
        assert f".{os.getpid()}-" in name


def test_writer_alive_reads_the_process_from_the_name(tmp_path):
    assert writer_alive(temporary_path(tmp_path / "a.npz"))  # this process
    done = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], check=True,
                          capture_output=True, text=True)  # fmt: skip
    ended = int(done.stdout)
    assert not writer_alive(tmp_path / f".a.npz.{ended}-0badf00d.tmp.npz")
    assert not writer_alive(tmp_path / f".a.npz.{ended}-0badf00d.tmp")  # older names
    assert writer_alive(tmp_path / f".a.npz.{os.getpid()}-0123abcd.tmp")
    assert not writer_alive(tmp_path / "a.npz")  # not a temporary name


def test_cache_dir_from_the_environment_with_tilde_expanded(monkeypatch, tmp_path):
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.setenv("DEMPREF_CACHE", "~/elsewhere")
    assert cache_dir() == tmp_path / "home" / "elsewhere"
    monkeypatch.setenv("DEMPREF_CACHE", str(tmp_path / "env-cache"))
    assert cache_dir() == tmp_path / "env-cache"


@pytest.mark.parametrize("value", [None, ""])
def test_cache_dir_defaults_to_the_home_cache(monkeypatch, tmp_path, value):
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    if value is None:
        monkeypatch.delenv("DEMPREF_CACHE", raising=False)
    else:
        monkeypatch.setenv("DEMPREF_CACHE", value)
    assert cache_dir() == tmp_path / "home" / ".cache" / "dempref"
