"""Hypothesis strategies of hostile files: ``.npz`` archives and JSON-lines datasets that are
valid, almost valid, lying, truncated, corrupted or plain noise."""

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
