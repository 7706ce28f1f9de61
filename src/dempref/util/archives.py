"""Bounded reading of ``.npz`` archives: every member's header is checked before inflating.

``numpy.load`` trusts an archive: it inflates a member in full before its
shape can be checked, lets a 300-byte file claim a 30 GiB array, and reports
a truncated or corrupt file as whichever of five exception types the layer
that noticed raises; :class:`zipfile.ZipFile` parses every entry of the zip
directory before the members can be counted (a directory of a million
entries: half a minute and 500 MiB). :func:`read_npz` first reads the
archive's end-of-central-directory record (and its ZIP64 record, if any)
itself, where :mod:`zipfile` will find it, and refuses a directory of more
than :data:`MAX_MEMBERS` entries or :data:`MAX_DIRECTORY_BYTES` bytes before
``ZipFile`` parses it. It then reads the zip directory and each member's
``.npy`` header (shape, dtype, compressed and uncompressed sizes), refuses
what is not a plain numeric or text array, what is larger than the caller
allows and what does not add up (a header whose shape does not match the
member's size), and only then inflates, at most the sizes the headers
promised. Every refusal is an :class:`~dempref.errors.InputError` that names
the file and says what was expected.
"""

from __future__ import annotations

import io
import os
import struct
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.lib import format as npy_format

from dempref.errors import InputError

MAX_MEMBERS = 64
"""Most arrays an archive may hold."""

MAX_DIRECTORY_BYTES = MAX_MEMBERS * 1024
"""Largest zip central directory accepted (bytes): an entry of an ``.npz`` written by
NumPy takes 46 bytes and its name (plus a ZIP64 extra field for large members)."""

DEFAULT_MAX_BYTES = 4 << 30
"""Default bound on the decoded size of all arrays of one archive (bytes)."""

NUMERIC_KINDS = frozenset("biuf")
"""dtype kinds read as numbers: bool, signed and unsigned integers, floats."""

TEXT_KINDS = frozenset("US")
"""dtype kinds read as text (feature names, metadata)."""

_NPY_MAGIC = b"\x93NUMPY"
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
_READ_ERRORS = (OSError, EOFError, ValueError, zipfile.BadZipFile, zlib.error, RuntimeError)


@dataclass(frozen=True)
class Member:
    """One array of an archive, as its headers describe it (nothing inflated).

    Attributes:
        name: the array's name (the member's file name without ``.npy``).
        shape: the array's shape.
        dtype: the array's dtype.
        compressed_size: bytes the member takes in the archive.
        file_size: bytes of the inflated ``.npy`` member (header included).
    """

    name: str
    shape: tuple[int, ...]
    dtype: np.dtype
    compressed_size: int
    file_size: int

    @property
    def nbytes(self) -> int:
        """Bytes of the decoded array."""
        return int(np.prod(self.shape, dtype=object)) * self.dtype.itemsize


def read_npz(
    source: str | os.PathLike | bytes,
    *,
    label: str | None = None,
    max_bytes: int = DEFAULT_MAX_BYTES,
    check: Callable[[dict[str, Member]], None] | None = None,
) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` archive, each checked from its header before it is inflated.

    Args:
        source: a path or the archive's bytes.
        label: how messages name the archive (default the path, or ``"the .npz"``).
        max_bytes: bound on the decoded size of all arrays together.
        check: called with the members' headers before anything is inflated;
            raises to refuse (e.g. a shape the caller cannot use).

    Returns:
        The arrays by name.

    Raises:
        InputError: the source is missing, empty, a single ``.npy``, not a zip
            archive, truncated or corrupt; a member is not an ``.npy`` array,
            holds Python objects (pickle), complex or structured values, or
            is larger than ``max_bytes``.
    """
    if isinstance(source, bytes | bytearray):
        data, where = bytes(source), label or "the .npz"
    else:
        where = label or repr(str(source))
        path = Path(source)
        if not path.is_file():
            raise InputError(f"{where} does not exist (expected an .npz archive).")
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise InputError(f"{where} cannot be read ({exc.strerror}).") from None
    _check_magic(data, where)
    _check_directory(data, where)
    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
    except _READ_ERRORS:
        raise InputError(
            f"{where} is not a readable .npz archive (truncated or corrupt); "
            "write it again with numpy.savez."
        ) from None
    with archive:
        members = _members(archive, where, max_bytes)
        if check is not None:
            check(members)
        return {name: _inflate(archive, m, where) for name, m in members.items()}


def _check_magic(data: bytes, where: str) -> None:
    if not data:
        raise InputError(f"{where} is empty; expected an .npz archive written by numpy.savez.")
    if data.startswith(_NPY_MAGIC):
        raise InputError(
            f"{where} is a single .npy array, not an .npz archive; "
            "save it with numpy.savez(path, features=array)."
        )
    if not data.startswith(_ZIP_MAGIC):
        raise InputError(
            f"{where} is not an .npz archive (it does not start like a zip file); "
            "write it with numpy.savez."
        )


_EOCD = struct.Struct("<4s4H2LH")  # end of central directory (22 bytes)
_EOCD64_LOCATOR = struct.Struct("<4sLQL")  # ZIP64 end of central directory locator (20 bytes)
_EOCD64 = struct.Struct("<4sQ2H2L4Q")  # ZIP64 end of central directory record (56 bytes)


def directory_size(data: bytes) -> tuple[int, int] | None:
    """The number of entries and the bytes of a zip archive's central directory, read from
    its end records as :mod:`zipfile` finds them (without a comment, the last 22 bytes;
    else the last signature in the final 64 KiB; the ZIP64 record just before its
    locator); ``None`` if there is no end record.

    Returns:
        ``(entries, directory_bytes)``; the entry count is the larger of the record's
        two counts (this disk's and the total).
    """
    end = len(data) - _EOCD.size
    if end < 0:
        return None
    if not (data[end : end + 4] == b"PK\x05\x06" and data[-2:] == b"\0\0"):
        start = max(len(data) - (1 << 16) - _EOCD.size, 0)
        end = data.rfind(b"PK\x05\x06", start)
        if end < 0 or end + _EOCD.size > len(data):
            return None
    _, _, _, this_disk, total, size, _, _ = _EOCD.unpack_from(data, end)
    entries = max(this_disk, total)
    locator = end - _EOCD64_LOCATOR.size
    if locator >= 0 and data[locator : locator + 4] == b"PK\x06\x07":
        record = locator - _EOCD64.size
        if record >= 0 and data[record : record + 4] == b"PK\x06\x06":
            fields = _EOCD64.unpack_from(data, record)
            entries, size = max(fields[6], fields[7]), fields[8]
    return entries, size


def _check_directory(data: bytes, where: str) -> None:
    """Refuse a zip directory too large to parse, from the end records alone."""
    found = directory_size(data)
    if found is None:
        return  # ZipFile refuses it as not a zip file
    entries, size = found
    if entries > MAX_MEMBERS:
        raise InputError(
            f"{where} lists {entries:,} files in its zip directory; an .npz holds at most "
            f"{MAX_MEMBERS} arrays."
        )
    if size > MAX_DIRECTORY_BYTES:
        raise InputError(
            f"{where} has a zip directory of {size:,} bytes; at most {MAX_DIRECTORY_BYTES:,} "
            f"are accepted ({MAX_MEMBERS} arrays with short names). Write it with numpy.savez."
        )


def _members(archive: zipfile.ZipFile, where: str, max_bytes: int) -> dict[str, Member]:
    infos = archive.infolist()
    if len(infos) > MAX_MEMBERS:
        raise InputError(f"{where} holds {len(infos)} files; an .npz holds at most {MAX_MEMBERS}.")
    members: dict[str, Member] = {}
    total = 0
    for info in infos:
        if not info.filename.endswith(".npy"):
            raise InputError(
                f"{where} holds {info.filename!r}, which is not an .npy array; "
                "an .npz holds only arrays (numpy.savez)."
            )
        member = _header(archive, info, where)
        total += member.nbytes
        if total > max_bytes:
            raise InputError(
                f"{where}: array {member.name!r} of shape {member.shape} ({member.dtype}) brings "
                f"the archive to {total:,} bytes decoded; at most {max_bytes:,} are accepted."
            )
        members[member.name] = member
    return members


def _header(archive: zipfile.ZipFile, info: zipfile.ZipInfo, where: str) -> Member:
    name = info.filename[: -len(".npy")]
    try:
        with archive.open(info) as stream:
            version = npy_format.read_magic(stream)
            if version == (1, 0):
                shape, fortran, dtype = npy_format.read_array_header_1_0(stream)
            else:
                shape, fortran, dtype = npy_format.read_array_header_2_0(stream)
            header_size = stream.tell()
    except _READ_ERRORS:
        raise InputError(
            f"{where}: array {name!r} has no readable .npy header (truncated or corrupt)."
        ) from None
    _check_dtype(dtype, name, where)
    member = Member(name, tuple(int(n) for n in shape), dtype, info.compress_size, info.file_size)
    if header_size + member.nbytes != info.file_size:
        raise InputError(
            f"{where}: array {name!r} claims shape {member.shape} of {dtype} "
            f"({member.nbytes:,} bytes) but the member holds {info.file_size - header_size:,} "
            "bytes of data; the file is truncated or damaged."
        )
    return member


def _check_dtype(dtype: np.dtype, name: str, where: str) -> None:
    if dtype.hasobject:
        raise InputError(
            f"{where}: array {name!r} holds Python objects (pickled data), which are never "
            "loaded; save plain numbers (float or int arrays)."
        )
    if dtype.kind == "c":
        raise InputError(
            f"{where}: array {name!r} is complex ({dtype}); features must be real numbers. "
            "Save the real part (array.real) if that is what you mean."
        )
    if dtype.kind not in NUMERIC_KINDS | TEXT_KINDS or dtype.fields is not None:
        raise InputError(
            f"{where}: array {name!r} has dtype {dtype}; expected numbers (bool, int, float) "
            "or text."
        )


def _inflate(archive: zipfile.ZipFile, member: Member, where: str) -> np.ndarray:
    try:
        with archive.open(member.name + ".npy") as stream:
            return npy_format.read_array(stream, allow_pickle=False)
    except _READ_ERRORS:
        raise InputError(
            f"{where}: array {member.name!r} cannot be inflated (the archive is corrupt); "
            "write it again with numpy.savez."
        ) from None
