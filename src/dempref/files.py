"""Where dempref keeps its files, and how it writes them: atomically.

:func:`atomic_write` writes a file to a temporary name next to it, then
renames it into place with :func:`os.replace`, so a reader sees either the
old file or the whole new one, never a partial write. The temporary name is
``.{name}.{pid}-{random}.tmp{suffix}``: unique per process and call, so two
processes writing the same file never share a temporary file, and ending in
the file's own suffix, so :func:`numpy.save` (``.npy``) and
:func:`numpy.savez` (``.npz``) write it under that name rather than adding one.

:func:`cache_dir` is the directory of the query sets and demonstrations
that dempref computes once and reuses.
"""

from __future__ import annotations

import os
import re
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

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


def atomic_write(path: str | os.PathLike, write: Callable[[Path], Any]) -> Path:
    """Write ``path`` whole or not at all: ``write(tmp)`` writes a temporary file, which
    then replaces ``path``.

    Args:
        path: the file to write; its folder must exist.
        write: called once with the temporary path (in the same folder, ending in
            ``path``'s suffix); it must create that file.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        Whatever ``write`` raises; the temporary file is then removed and
        ``path`` is left as it was.
    """
    target = Path(path)
    tmp = temporary_path(target)
    try:
        write(tmp)
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    return target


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
