"""Where dempref keeps its files, and how it writes them: atomically.

:func:`atomic_write` writes a file to a temporary name next to it, then
renames it into place with :func:`os.replace`, so a reader sees either the
old file or the whole new one, never a partial write. The temporary name is
``.{name}.{pid}-{random}.tmp{suffix}``: unique per process and call, so two
processes writing the same file never share a temporary file, and ending in
the file's own suffix, so :func:`numpy.save` (``.npy``) and
:func:`numpy.savez` (``.npz``) write it under that name rather than adding one.

What it writes to (:func:`output_target`):

- a regular file, or a name that does not exist yet: written as above;
- a symbolic link: **followed** to the file it points to (through every link,
  as ``open`` would), which is then written as above, next to itself, so
  the link stays a link and its target gets the new content (a dangling
  link creates its target);
- anything else that exists — a directory, a character or block device
  (``/dev/full``, ``/dev/null``), a FIFO, a socket, a pipe or terminal named
  through ``/proc/self/fd`` — is **refused** with
  :class:`~dempref.errors.InputError` before anything is written: a rename
  would replace the device or pipe with a regular file (as root, ``/dev/full``
  itself), and it is never written through.

A write that fails for the disk's reasons (``ENOSPC``: the disk is full;
``EDQUOT``, ``EROFS``, permissions) is reported as
:class:`~dempref.errors.OutputError` naming the file and the reason, and the
old file is left as it was. The command line turns both errors into one line
and exit code 2.

:func:`cache_dir` is the directory of the query sets and demonstrations
that dempref computes once and reuses.
"""

from __future__ import annotations

import errno
import os
import re
import stat
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

from dempref.errors import InputError, OutputError

CACHE_ENV = "DEMPREF_CACHE"
"""Environment variable naming the cache directory (:func:`cache_dir`)."""

_TEMPORARY = re.compile(r"\.(\d+)-[0-9a-f]{8}\.tmp(\.[^.]*)?$")


def cache_dir() -> Path:
    """``$DEMPREF_CACHE`` (with ``~`` expanded) if set and not empty, else ``~/.cache/dempref``."""
    configured = os.environ.get(CACHE_ENV)
    return Path(configured).expanduser() if configured else Path.home() / ".cache" / "dempref"


def temporary_path(path: str | os.PathLike) -> Path:
    """A fresh temporary name for writing ``path``: ``.{name}.{pid}-{random}.tmp{suffix}``."""
    target = Path(path)
    return target.with_name(
        f".{target.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp{target.suffix}"
    )


_FULL = (errno.ENOSPC, errno.EDQUOT)

_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
)


def _kind(mode: int) -> str:
    return next((kind for test, kind in _KINDS if test(mode)), "not a regular file")


def output_target(path: str | os.PathLike) -> Path:
    """The file :func:`atomic_write` writes for ``path``: ``path`` itself if it is a regular
    file or does not exist, the file a symbolic link leads to, never anything else.

    Raises:
        InputError: ``path`` is (or leads to) a directory, a device, a FIFO, a socket or
            anything else that is not a regular file.
    """
    given = Path(path)
    try:
        mode = os.stat(given).st_mode  # follows links, /proc/self/fd/N to the pipe itself
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise InputError(f"{str(given)!r} cannot be written ({exc.strerror}).") from None
    if mode is not None and not stat.S_ISREG(mode):
        raise InputError(
            f"{str(given)!r} is {_kind(mode)}, not a regular file; dempref writes its results "
            "to regular files only. Give a file name."
        )
    return Path(os.path.realpath(given)) if given.is_symlink() else given


def atomic_write(path: str | os.PathLike, write: Callable[[Path], Any]) -> Path:
    """Write ``path`` whole or not at all: ``write(tmp)`` writes a temporary file, which
    then replaces ``path`` (or the file a symbolic link ``path`` leads to).

    Args:
        path: the file to write: a regular file, a new name, or a symbolic link to
            either (followed); its folder must exist.
        write: called once with the temporary path (in the target's folder, ending in
            ``path``'s suffix); it must create that file.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        InputError: ``path`` is not a regular file (a device, FIFO, socket or
            directory; :func:`output_target`); nothing is written.
        OutputError: writing or renaming failed for a reason of the file system (a
            full disk, a read-only one, no permission); ``path`` is left as it was.
        Whatever else ``write`` raises; the temporary file is then removed and
        ``path`` is left as it was.
    """
    given = Path(path)
    target = output_target(given)
    tmp = temporary_path(target)
    try:
        write(tmp)
        output_target(target)  # nothing took its place meanwhile that a rename would replace
        os.replace(tmp, target)
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise OutputError(
            f"{str(given)!r} could not be written ({reason}); it is left as it was."
            + (" Free some space, or write it elsewhere." if exc.errno in _FULL else "")
        ) from exc
    finally:
        tmp.unlink(missing_ok=True)
    return given


def atomic_write_text(path: str | os.PathLike, text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (:func:`atomic_write`)."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding=encoding))


def writer_alive(tmp: str | os.PathLike) -> bool:
    """Whether the process that named temporary file ``tmp`` (:func:`temporary_path`) runs.

    A name that is not such a temporary name, or names a process that has
    ended, gives ``False``: the file was left by a killed writer.
    """
    match = _TEMPORARY.search(Path(tmp).name)
    if match is None:
        return False
    try:
        os.kill(int(match.group(1)), 0)
    except (ProcessLookupError, OverflowError):
        return False
    except PermissionError:
        return True  # it exists, run by someone else
    return True
