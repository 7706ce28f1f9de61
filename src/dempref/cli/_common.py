"""Helpers shared by the subcommands: terminal output, argument types, output checks."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import socket
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dempref.cli import _names
from dempref.errors import InputError
from dempref.util.files import atomic_write_text, output_target

if TYPE_CHECKING:
    from tqdm import tqdm


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit code 2), like the
    errors of the commands themselves."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _integer(text: str, minimum: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer; got {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}; got {value}")
    return value


def nonnegative_int(text: str) -> int:
    """An integer >= 0, e.g. a seed (an argparse type)."""
    return _integer(text, 0)


def positive_int(text: str) -> int:
    """An integer >= 1 (an argparse type)."""
    return _integer(text, 1)


def check_output_file(option: str, path: str | os.PathLike | None) -> None:
    """Make sure ``path`` can be written, before a long run whose result would be lost.

    Raises:
        InputError: ``path`` is a directory, a device, a FIFO or a socket (a symbolic
            link is followed: :func:`dempref.util.files.output_target`), lies under a file,
            or cannot be created.
    """
    if path is None:
        return
    out = Path(path)
    if out.is_dir():
        raise InputError(f"{option} {str(out)!r} is a directory; give a file name.")
    try:
        target = output_target(out)
    except InputError as exc:
        raise InputError(f"{option} {exc}") from None
    _check_writable_dir(option, target.parent, str(out))


def check_output_dir(option: str, path: str | os.PathLike) -> None:
    """Make sure files can be written in the folder ``path`` (created if missing)."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(f"{option} {str(out)!r} is a file; give a folder.")
    _check_writable_dir(option, out, str(out))


def _check_writable_dir(option: str, folder: Path, shown: str) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".dempref-write-check-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise InputError(f"{option} {shown!r} cannot be written ({reason}).") from None


def user_beta(text: str) -> float:
    """A simulated user's rationality: a number >= 0, or ``inf`` (an argparse type)."""
    from dempref.users import check_user_beta

    try:
        return float(check_user_beta(text))  # type: ignore[arg-type]
    except InputError:
        raise argparse.ArgumentTypeError(
            f"expected a number >= 0, or inf for a user who always picks the better option; "
            f"got {text!r}"
        ) from None


SQLITE_HEADER = b"SQLite format 3\x00"


def check_database(option: str, path: str | os.PathLike) -> None:
    """Make sure ``path`` is a SQLite database or a new file that can be created.

    Raises:
        InputError: ``path`` is a directory, a device or another file that is not a
            SQLite database, or its folder cannot be created or written.
    """
    db = Path(path)
    if db.is_dir():
        raise InputError(f"{option} {str(db)!r} is a directory; give the database's file name.")
    try:
        target = output_target(db)
    except InputError as exc:
        raise InputError(f"{option} {exc}") from None
    if target.exists():
        try:
            with open(target, "rb") as handle:
                header = handle.read(len(SQLITE_HEADER))
        except OSError as exc:
            raise InputError(f"{option} {str(db)!r} cannot be read ({exc.strerror}).") from None
        if header and header != SQLITE_HEADER:
            raise InputError(
                f"{option} {str(db)!r} is not a SQLite database (it does not start like one); "
                "give a new file name, or a database dempref made."
            )
    _check_writable_dir(option, target.parent, str(db))


@contextlib.contextmanager
def database_errors(option: str, path: str | os.PathLike) -> Iterator[None]:
    """Turn SQLite's refusal of a damaged database into one line naming ``option``."""
    import sqlite3

    try:
        yield
    except sqlite3.DatabaseError as exc:
        raise InputError(
            f"{option} {str(path)!r} cannot be used as a database ({exc}); give a new file "
            "name, or a database dempref made."
        ) from None


RAY_PROBE_SECONDS = 5.0
"""How long ``--address`` may take to answer a TCP connection before it is refused."""


def check_ray_address(option: str, address: str | None) -> None:
    """Make sure something answers at a Ray cluster's ``host:port`` (or
    ``ray://host:port``) before a run waits minutes for it; ``None``, ``auto`` and
    ``local`` are Ray's to resolve.

    Raises:
        InputError: the address is not ``host:port``, or nothing answers there.
    """
    if address is None or address in ("auto", "local"):
        return
    text = address.removeprefix("ray://")
    host, _, port_text = text.rpartition(":")
    host = host.strip("[]")
    if not host or not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
        raise InputError(
            f"{option} {address!r} is not a Ray cluster address; expected HOST:PORT "
            "(e.g. 10.0.0.5:6379), ray://HOST:PORT, or auto."
        )
    try:
        with socket.create_connection((host, int(port_text)), timeout=RAY_PROBE_SECONDS):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise InputError(
            f"{option} {address!r}: no Ray cluster answers there ({reason}); start one with "
            "`ray start --head` or drop --address for a local Ray."
        ) from None


@contextlib.contextmanager
def ray_errors(option: str, address: str | None) -> Iterator[None]:
    """Turn Ray's refusal to connect (authentication, a version mismatch, a timeout)
    into one line naming ``option``."""
    try:
        yield
    except Exception as exc:
        module = type(exc).__module__ or ""
        if not (module == "ray" or module.startswith("ray.")) and not isinstance(
            exc, ConnectionError
        ):
            raise
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        where = f"the Ray cluster at {address!r}" if address else "a local Ray"
        raise InputError(
            f"{option}: {where} could not be used ({type(exc).__name__}: {first[:200]})."
        ) from None


def float_list(text: str) -> tuple[float, ...]:
    """Parse ``"0.5,-0.2,0.1"`` into floats (an argparse type)."""
    try:
        return tuple(float(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers such as 0.5,-0.2,0.1; got {text!r}"
        ) from None


def progress(total: int, description: str, *, disable: bool = False, unit: str = "query") -> tqdm:
    """A progress bar on stderr (hidden when stderr is not a terminal and CI is set)."""
    from tqdm import tqdm  # here: the parsers (and --help) do without it

    quiet = disable or (os.environ.get("CI") and not sys.stderr.isatty())
    return tqdm(
        total=total,
        desc=description,
        unit=unit,
        leave=False,
        disable=bool(quiet),
        file=sys.stderr,
    )


def write_json(path: str | os.PathLike, payload: Any) -> Path:
    """Write ``payload`` as indented JSON atomically and return the path."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(out, json.dumps(payload, indent=2) + "\n")


def add_domain_features_argument(parser: argparse.ArgumentParser) -> None:
    """``--domain-features {default,paper}``: which feature map of ``--domain`` (or
    ``--domains``) to use; read it back with :func:`domain_key`."""
    parser.add_argument(
        "--domain-features",
        choices=_names.FEATURE_MAPS,
        default="default",
        help="the domain's feature map: ours (default) or the one of the authors' code "
        "(paper; driver, lunar_lander, fetch and lds have one, see docs/domains.md)",
    )


def domain_key(name: str, features: str) -> str:
    """The registry key of domain ``name`` with feature map ``features`` (``"driver"``,
    ``"driver@paper"``), for :func:`dempref.domains.make` and the query-set cache.

    Raises:
        InputError: an unknown domain, or one without that feature map.
    """
    from dempref.domains import resolve_key

    try:
        return resolve_key(name, features)
    except InputError as exc:
        if features == "default":
            raise
        raise InputError(f"--domain-features {features}: {exc}") from None
