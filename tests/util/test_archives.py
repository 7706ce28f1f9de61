"""Bounded .npz reading: a valid archive reads as numpy reads it; anything else is one
InputError naming the problem, decided from the headers before inflating."""

import io

import numpy as np
import pytest
from hypothesis import given, settings

from dempref.errors import InputError
from dempref.util.archives import read_npz
from hostile import hostile_npz, lying_npz, plain_npz


def _numpy_reads(data):
    """What numpy.load gives (pickles refused), or None when it cannot read the bytes."""
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as archive:
            return {k: archive[k] for k in archive.files}
    except Exception:  # noqa: BLE001 - the reference fails in many ways, all mean "unreadable"
        return None


@settings(max_examples=150)
@given(hostile_npz())
def test_any_bytes_read_as_numpy_reads_them_or_raise_one_input_error(data):
    try:
        arrays = read_npz(data)
    except InputError as exc:
        assert str(exc)
        return
    reference = _numpy_reads(data)
    assert reference is not None and set(arrays) == set(reference)
    for name, array in arrays.items():
        assert array.dtype.kind in "biufUS"
        assert array.dtype == reference[name].dtype
        np.testing.assert_array_equal(array, reference[name])


@settings(max_examples=60)
@given(plain_npz())
def test_real_archives_of_numbers_and_text_are_read_exactly(data):
    reference = _numpy_reads(data)  # None: pickled objects, which numpy refuses too
    plain = reference is not None and all(
        a.dtype.kind in "biufUS" and not a.dtype.fields for a in reference.values()
    )
    if not plain:
        with pytest.raises(InputError):
            read_npz(data)
        return
    arrays = read_npz(data)
    assert set(arrays) == set(reference)
    for name in arrays:
        np.testing.assert_array_equal(arrays[name], reference[name])


@settings(max_examples=40)
@given(lying_npz())
def test_a_header_that_does_not_match_its_data_is_refused(data):
    with pytest.raises(InputError):
        read_npz(data)


def test_the_caller_refuses_from_the_headers_before_anything_is_inflated(monkeypatch):
    from dempref.util import archives

    buffer = io.BytesIO()
    np.savez_compressed(buffer, features=np.zeros((1000, 2)), names=np.array(["a", "b"]))
    seen = {}

    def refuse(members):
        seen.update({k: (m.shape, str(m.dtype), m.nbytes) for k, m in members.items()})
        raise InputError("refused")

    monkeypatch.setattr(archives, "_inflate", lambda *a: pytest.fail("inflated"))
    with pytest.raises(InputError, match="refused"):
        read_npz(buffer.getvalue(), check=refuse)
    assert seen == {"features": ((1000, 2), "float64", 16000), "names": ((2,), "<U1", 8)}


def test_max_bytes_bounds_the_decoded_total():
    buffer = io.BytesIO()
    np.savez(buffer, a=np.zeros(100), b=np.zeros(100))
    assert set(read_npz(buffer.getvalue(), max_bytes=1600)) == {"a", "b"}
    with pytest.raises(InputError, match="at most 1,599"):
        read_npz(buffer.getvalue(), max_bytes=1599)


@pytest.mark.parametrize(
    ("data", "words"),
    [
        (b"", "empty"),
        (b"\x93NUMPY\x01\x00", "single .npy"),
        (b"hello", "not an .npz archive"),
        (b"PK\x03\x04broken", "truncated or corrupt"),
    ],
)
def test_what_is_not_an_archive_is_named(data, words):
    with pytest.raises(InputError, match=words):
        read_npz(data, label="`features`")
