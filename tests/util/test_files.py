"""Atomic writes and the cache directory."""

import os
import subprocess
import sys

import numpy as np
import pytest

from dempref.util.files import (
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


# ----- what atomic_write writes to: regular files, through links, never devices ---------------
def _write(path, text="new"):
    return atomic_write_text(path, text)


@pytest.mark.parametrize("device", ["/dev/full", "/dev/null"])
def test_a_device_is_refused_and_stays_a_device(device):
    import stat

    from dempref.errors import InputError

    with pytest.raises(InputError, match="is a character device, not a regular file"):
        _write(device)
    assert stat.S_ISCHR(os.stat(device).st_mode)


def test_a_fifo_is_refused_unopened(tmp_path):
    import stat

    from dempref.errors import InputError

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="is a FIFO"):  # opening it would block: never opened
        _write(fifo)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]


def test_a_socket_is_refused(tmp_path):
    import socket
    import stat

    from dempref.errors import InputError

    path = tmp_path / "sock"
    with socket.socket(socket.AF_UNIX) as server:
        server.bind(str(path))
        with pytest.raises(InputError, match="is a socket"):
            _write(path)
    assert stat.S_ISSOCK(os.lstat(path).st_mode)


def test_a_pipe_named_through_proc_self_fd_is_refused():
    from dempref.errors import InputError

    read, write = os.pipe()
    try:
        with pytest.raises(InputError, match="FIFO"):
            _write(f"/proc/self/fd/{write}")
    finally:
        os.close(read)
        os.close(write)


def test_a_directory_is_refused(tmp_path):
    from dempref.errors import InputError

    with pytest.raises(InputError, match="is a directory"):
        _write(tmp_path)


def test_a_symlink_is_followed_and_stays_a_link(tmp_path):
    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "result.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    chain = tmp_path / "chain.json"
    chain.symlink_to(link)
    assert _write(chain, "through two links") == chain
    assert chain.is_symlink() and link.is_symlink()
    assert target.read_text() == "through two links"
    assert sorted(p.name for p in (tmp_path / "real").iterdir()) == ["result.json"]


def test_a_dangling_symlink_creates_its_target(tmp_path):
    link = tmp_path / "link.json"
    link.symlink_to(tmp_path / "made.json")
    _write(link, "made")
    assert link.is_symlink() and (tmp_path / "made.json").read_text() == "made"


def test_a_symlink_to_a_device_is_refused(tmp_path):
    import stat

    from dempref.errors import InputError

    link = tmp_path / "out.json"
    link.symlink_to("/dev/full")
    with pytest.raises(InputError, match="character device"):
        _write(link)
    assert link.is_symlink() and stat.S_ISCHR(os.stat("/dev/full").st_mode)


def test_a_full_disk_is_an_error_and_the_old_file_stays(small_disk):
    from dempref.errors import OutputError
    from hostile import fill_disk

    full_disk = small_disk
    path = full_disk / "result.json"
    path.write_text("old")
    fill_disk(full_disk)
    with pytest.raises(OutputError, match="No space left on device") as error:
        _write(path, "x" * 200_000)
    assert isinstance(error.value, OSError) and "left as it was" in str(error.value)
    assert path.read_text() == "old"
    assert sorted(p.name for p in full_disk.iterdir()) == ["filler", "result.json"]


def test_a_writer_that_meets_a_full_disk_is_an_output_error(tmp_path):
    """Without the right to mount a small disk: the error a writer gets from a full one."""
    import errno

    from dempref.errors import OutputError

    path = tmp_path / "out.npz"
    path.write_text("old")

    def full(tmp):
        tmp.write_bytes(b"partial")
        with open("/dev/full", "wb") as device:
            device.write(b"x" * 10_000)  # ENOSPC, from the kernel

    with pytest.raises(OutputError, match="No space left on device") as error:
        atomic_write(path, full)
    assert error.value.__cause__.errno == errno.ENOSPC
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["out.npz"]
