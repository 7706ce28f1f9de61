"""Hostile input and surroundings: Hypothesis strategies of ``.npz`` archives and JSON-lines
datasets that are valid, almost valid, lying, truncated, corrupted or plain noise; memory
and time bombs (GIFs, zip directories); a full disk."""

import io
import json
import struct
import zipfile

import numpy as np
from hypothesis import strategies as st

DTYPES = ["<f8", "<f4", "<i8", "|u1", "|b1", "<c16", "<U5", "|O", "<f8,<i4", "|V8", "<m8[s]"]


def _npz_bytes(arrays, compressed):
    buffer = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buffer, **arrays)
    return buffer.getvalue()


@st.composite
def plain_npz(draw):
    """A real archive: a ``features`` array of any shape and dtype, maybe more arrays."""
    shape = tuple(draw(st.lists(st.integers(0, 6), min_size=0, max_size=3)))
    dtype = draw(st.sampled_from(DTYPES))
    size = int(np.prod(shape))
    if dtype == "|O":
        values = np.empty(size, dtype=object)
        values[:] = [draw(st.sampled_from([1, "x", None, (1, 2)])) for _ in range(size)]
        array = values.reshape(shape)
    elif dtype.startswith("<U"):
        array = np.array(draw(st.lists(st.text(max_size=5), min_size=size, max_size=size)))
        array = array.reshape(shape) if size else np.array([], dtype=dtype).reshape(shape)
    else:
        raw = draw(st.binary(min_size=size * 16, max_size=size * 16))
        array = np.frombuffer(raw, dtype=np.uint8)[: size * np.dtype(dtype).itemsize]
        array = array.view(dtype).reshape(shape) if size else np.zeros(shape, dtype=dtype)
    name = draw(st.sampled_from(["features", "features", "queries", "other"]))
    arrays = {name: array}
    if draw(st.booleans()):
        arrays["names"] = np.array(draw(st.lists(st.text(max_size=4), max_size=4)), dtype=str)
    return _npz_bytes(arrays, draw(st.booleans()))


@st.composite
def lying_npz(draw):
    """An archive whose ``.npy`` header claims a shape its data do not have."""
    shape = tuple(draw(st.lists(st.integers(0, 3_000_000_000), min_size=1, max_size=3)))
    dtype = draw(st.sampled_from(["<f8", "<i4", "|O", "<c8"]))
    header = repr({"descr": dtype, "fortran_order": False, "shape": shape}).encode()
    header += b" " * (63 - (len(header) + 10) % 64) + b"\n"
    body = draw(st.binary(max_size=64))
    if len(body) == int(np.prod(shape, dtype=object)) * np.dtype(dtype).itemsize:
        body += b"\0"  # always a lie
    npy = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header + body
    buffer = io.BytesIO()
    method = draw(st.sampled_from([zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED]))
    with zipfile.ZipFile(buffer, "w", compression=method) as archive:
        name = draw(st.sampled_from(["features.npy", "features", "x/../features.npy"]))
        archive.writestr(name, npy)
    return buffer.getvalue()


@st.composite
def damaged(draw, base):
    """``base`` truncated, with flipped bytes, or both."""
    data = bytearray(draw(base))
    if data and draw(st.booleans()):
        data = data[: draw(st.integers(0, len(data) - 1))]
    for _ in range(draw(st.integers(0, 4))):
        if data:
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= draw(st.integers(1, 255))
    return bytes(data)


def hostile_npz():
    """Any of: real archives of odd arrays, lying headers, damaged archives, noise, ``.npy``."""
    npy = st.builds(
        lambda a: (lambda b: (np.save(b, a), b.getvalue())[1])(io.BytesIO()),
        st.just(np.ones((3, 2))),
    )
    return st.one_of(
        plain_npz(),
        lying_npz(),
        damaged(plain_npz()),
        st.binary(max_size=200),
        st.just(b""),
        npy,
    )


JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=8),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4)
    ),
    max_leaves=12,
)


def _valid_dataset_lines():
    header = {
        "format": "dempref-dataset",
        "version": 1,
        "d": 2,
        "choice": {"name": "strict", "beta": 1.0},
        "feature_names": ["a", "b"],
    }
    return [
        json.dumps(header),
        json.dumps({"kind": "demonstration", "features": [0.5, -0.2]}),
        json.dumps({"kind": "query", "options": [[0.1, 0.2], [0.3, -0.1]], "answer": 0}),
    ]


@st.composite
def hostile_jsonl(draw):
    """A dataset file's bytes: a valid file with lines replaced, fields changed, deep nesting,
    bytes that are not UTF-8, or plain noise."""
    kind = draw(st.sampled_from(["fields", "line", "nested", "bytes", "noise"]))
    lines = [line.encode() for line in _valid_dataset_lines()]
    if kind == "noise":
        return draw(st.binary(max_size=300))
    i = draw(st.integers(0, len(lines) - 1))
    if kind == "fields":
        record = json.loads(lines[i])
        key = draw(st.sampled_from(sorted(record) + ["extra"]))
        record[key] = draw(JSON_VALUES)
        lines[i] = json.dumps(record).encode()
    elif kind == "line":
        lines[i] = json.dumps(draw(JSON_VALUES)).encode()
    elif kind == "nested":
        depth = draw(st.integers(100, 200_000))
        lines[i] = b"[" * depth + b"]" * draw(st.sampled_from([depth, 0]))
    else:
        lines[i] = draw(st.binary(min_size=1, max_size=40)) + b"\xff\xfe"
    return b"\n".join(lines) + b"\n"


# ----- memory and time bombs ------------------------------------------------------------------
_GIF_PIXEL = b"\x02\x02\x44\x01\x00"
"""LZW data of one pixel of colour 0: code size 2, one 2-byte sub-block (clear, 0, end), end."""


def gif_of_frames(screen, frames):
    """A GIF89a built block by block: a logical screen ``(width, height)`` with a two-colour
    table, then one frame per ``(left, top, width, height, disposal)``, each holding the LZW
    data of a single pixel (a decoder fills the rest of the frame)."""
    out = bytearray(b"GIF89a" + struct.pack("<HHBBB", *screen, 0x80, 0, 0) + b"\0\0\0\xff\xff\xff")
    for left, top, width, height, disposal in frames:
        out += b"\x21\xf9\x04" + bytes([disposal << 2]) + b"\x04\x00\x00\x00"  # graphic control
        out += b"\x2c" + struct.pack("<4HB", left, top, width, height, 0) + _GIF_PIXEL
    return bytes(out + b"\x3b")


def gif_disposal_bomb(side=13_000):
    """A GIF of a 1 x 1 screen whose second frame declares ``side x side`` with disposal 2
    (restore to background): Pillow allocates the frame's extent when it seeks to it."""
    return gif_of_frames((1, 1), [(0, 0, 1, 1, 1), (0, 0, side, side, 2)])


def gif_of_tiny_frames(n_frames=300_000):
    """``n_frames`` frames of 1 x 1 pixels (6.9 MB for 300,000): within any pixel budget,
    but each frame costs Pillow a seek and a conversion."""
    return gif_of_frames((1, 1), [(0, 0, 1, 1, 1)] * n_frames)


def zip_directory_bomb(n_entries=1_000_000):
    """An ``.npz`` with one real array (``features``, (4, 3)) whose central directory lists it
    ``n_entries`` times under distinct names (a ZIP64 end record holds the count): about
    52 bytes per entry, all parsed by ``zipfile.ZipFile`` before anything can count them."""
    buffer = io.BytesIO()
    np.save(buffer, np.ones((4, 3)))
    member = buffer.getvalue()
    crc = zipfile.crc32(member)
    name = b"features.npy"
    local = struct.pack(
        "<4s5H3L2H", b"PK\x03\x04", 20, 0, 0, 0, 0, crc, len(member), len(member), len(name), 0
    )
    out = bytearray(local + name + member)
    directory_start = len(out)
    for i in range(n_entries):
        entry_name = name if i == 0 else b"f%07d.npy" % i
        out += struct.pack(
            "<4s6H3L5H2L", b"PK\x01\x02", 20, 20, 0, 0, 0, 0, crc, len(member), len(member),
            len(entry_name), 0, 0, 0, 0, 0, 0,
        )  # fmt: skip
        out += entry_name
    directory_size = len(out) - directory_start
    record64 = len(out)
    out += struct.pack(
        "<4sQ2H2L4Q", b"PK\x06\x06", 44, 45, 45, 0, 0, n_entries, n_entries, directory_size,
        directory_start,
    )  # fmt: skip
    out += struct.pack("<4sLQL", b"PK\x06\x07", 0, record64, 1)
    count = min(n_entries, 0xFFFF)
    out += struct.pack(
        "<4s4H2LH", b"PK\x05\x06", 0, 0, count, count, min(directory_size, 0xFFFFFFFF),
        min(directory_start, 0xFFFFFFFF), 0,
    )  # fmt: skip
    return bytes(out)


def fill_disk(folder):
    """Fill the file system of ``folder`` to its last byte (a file ``filler``)."""
    with open(folder / "filler", "ab", buffering=0) as filler:
        for size in (1 << 16, 1 << 12, 1 << 8, 1):
            try:
                while True:
                    filler.write(b"\0" * size)
            except OSError:
                pass
