"""Hostile uploads of trajectory sets: every one is a 4xx with a message, none inflates
more than its headers allow, none is stored under a type its bytes do not have."""

import io
import struct
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dempref.util import media


def _npz(**arrays):
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def _gif(n_frames=5, size=16):
    rng = np.random.default_rng(n_frames)  # noise: no two frames alike, none merged
    frames = [rng.integers(0, 256, (size, size, 3), dtype=np.uint8) for _ in range(n_frames)]
    return media.gif(frames, 5.0)


def _post(client, archive, files):
    parts = [("features", ("set.npz", archive, "application/octet-stream"))]
    parts += [("media", (name, data, "application/octet-stream")) for name, data in files]
    return client.post("/api/trajectory-sets", files=parts)


def _huge_header_npz(shape, dtype="<f8"):
    """An .npz whose one member has a header claiming ``shape`` and no data (314 bytes)."""
    header = {"descr": dtype, "fortran_order": False, "shape": shape}
    text = repr(header).encode()
    text += b" " * (63 - (len(text) + 10) % 64) + b"\n"
    npy = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(text)) + text
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr("features.npy", npy)
    return buffer.getvalue()


def _truncated():
    data = _npz(features=np.ones((4, 3)))
    return data[: len(data) // 2]


def _corrupt_deflate():
    buffer = io.BytesIO()
    np.savez_compressed(buffer, features=np.random.default_rng(0).normal(size=(400, 3)))
    data = bytearray(buffer.getvalue())
    start = data.index(b"features.npy") + len(b"features.npy") + 60
    for i in range(start, start + 40):
        data[i] ^= 0x5A
    return bytes(data)


def _npy():
    buffer = io.BytesIO()
    np.save(buffer, np.ones((4, 3)))
    return buffer.getvalue()


BAD_ARCHIVES = {
    "npy": (_npy, "single .npy"),
    "empty": (lambda: b"", "empty"),
    "truncated": (_truncated, "truncated"),
    "corrupt deflate": (_corrupt_deflate, "corrupt"),
    "header claims 2e9 rows": (lambda: _huge_header_npz((2_000_000_000, 2)), "2000000000"),
    "complex": (lambda: _npz(features=np.ones((4, 3)) * (1 + 2j)), "complex"),
    "object": (
        lambda: _npz_pickled(),
        "Python objects",
    ),
}


def _npz_pickled():
    buffer = io.BytesIO()
    np.savez(buffer, features=np.array([{"a": 1}] * 4, dtype=object))
    return buffer.getvalue()


@pytest.mark.parametrize("case", sorted(BAD_ARCHIVES))
def test_each_bad_features_archive_is_a_400_naming_the_problem(client, case):
    make, words = BAD_ARCHIVES[case]
    response = _post(client, make(), [(f"{i}.gif", _gif()) for i in range(4)])
    assert response.status_code == 400, response.text
    assert words in response.json()["detail"]


def test_a_zip_bomb_of_zeros_is_refused_from_its_header(client):
    """(25,000,000, 2) zeros: a few hundred KB compressed, 400 MB inflated; refused unread."""
    import tracemalloc

    buffer = io.BytesIO()
    np.savez_compressed(buffer, features=np.zeros((25_000_000, 2)))
    archive = buffer.getvalue()
    assert len(archive) < 1_000_000
    tracemalloc.start()
    response = _post(client, archive, [("0.gif", _gif())])
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert response.status_code == 400
    assert "25000000" in response.json()["detail"] and "at most" in response.json()["detail"]
    assert peak < 50 * 2**20  # nothing near the 400 MB the archive inflates to


def test_gif_bytes_named_mp4_are_refused_and_nothing_is_stored(client):
    response = _post(client, _npz(features=np.ones((2, 3))), [("x.mp4", _gif()), ("y.gif", _gif())])
    assert response.status_code == 400
    assert "GIF" in response.json()["detail"] and ".gif" in response.json()["detail"]
    assert client.app.state.manager.store._query("SELECT COUNT(*) FROM trajectory_sets")[0][0] == 0


def test_an_upload_is_served_with_the_type_its_bytes_have(client, start_session):
    features = np.random.default_rng(1).normal(size=(2, 3))
    response = _post(client, _npz(features=features), [("a.gif", _gif()), ("b.GIF", _gif())])
    assert response.status_code == 201, response.text
    sid, headers = start_session(client, domain=response.json()["domain"])
    served = client.get(f"/api/sessions/{sid}/media/t0/animation.mp4", headers=headers)
    assert served.status_code == 200 and served.headers["content-type"] == "image/gif"


def test_a_broken_webm_gets_a_short_message_without_paths(client):
    garbage = b"\x1a\x45\xdf\xa3" + bytes(range(256)) * 4
    response = _post(client, _npz(features=np.eye(2, 3)), [("a.webm", garbage)] * 2)
    assert response.status_code == 400
    detail = response.json()["detail"]
    assert len(detail) < 300 and "/tmp" not in detail and "ffmpeg version" not in detail


def test_many_large_gif_frames_are_refused_by_the_pixel_budget(client, monkeypatch):
    """Frames are counted before they are decoded: the budget ends the upload early."""
    from dempref.app import uploads

    monkeypatch.setattr(uploads, "MAX_ANIMATION_PIXELS", 20 * 64 * 64)
    response = _post(client, _npz(features=np.eye(2, 3)), [("a.gif", _gif(30, 64))] * 2)
    assert response.status_code == 400
    assert "pixels" in response.json()["detail"]
    ok = _post(client, _npz(features=np.eye(2, 3)), [("a.gif", _gif(20, 64))] * 2)
    assert ok.status_code == 201, ok.text


def test_frames_larger_than_the_side_limit_are_refused(client, monkeypatch):
    from dempref.app import uploads

    monkeypatch.setattr(uploads, "MAX_SIDE", 32)
    response = _post(client, _npz(features=np.eye(2, 3)), [("a.gif", _gif(2, 64))] * 2)
    assert response.status_code == 400 and "64x64" in response.json()["detail"]


def test_long_animations_keep_at_most_max_frames_in_the_strip(client, start_session):
    response = _post(client, _npz(features=np.ones((2, 3))), [("a.gif", _gif(300, 8))] * 2)
    assert response.status_code == 201, response.text
    sid, headers = start_session(client, domain=response.json()["domain"])
    meta = client.get(f"/api/sessions/{sid}/media/t0", headers=headers).json()
    assert 60 <= meta["n_frames"] <= media.MAX_FRAMES


def test_a_chunked_json_body_over_the_limit_is_a_413(client):
    def chunks():
        yield b'{"domain": "'
        for _ in range(1200):
            yield b"x" * 1024
        yield b'"}'

    response = client.post(
        "/api/sessions", content=chunks(), headers={"Content-Type": "application/json"}
    )
    assert response.status_code == 413
    assert "larger than" in response.json()["detail"]


@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_hypothesis_hostile_archives_never_reach_a_5xx(client, data):
    from hostile import hostile_npz

    archive = data.draw(hostile_npz())
    response = _post(client, archive, [("a.gif", _gif(2, 8))] * 2)
    assert response.status_code in (201, 400), response.text
    assert response.json()["detail" if response.status_code == 400 else "id"]


# ----- bombs: refused from the file's own structure, before a decoder sees it ------------------
def _never_opened(monkeypatch):
    import PIL.Image

    monkeypatch.setattr(PIL.Image, "open", lambda *a, **k: pytest.fail("Pillow opened the GIF"))


def test_a_gif_disposal_bomb_is_refused_before_pillow_opens_it(client, monkeypatch):
    """85 bytes whose second frame declares 13,000 x 13,000 with disposal 2: Pillow would
    allocate the frame's extent (640 MiB) on seeking to it."""
    from hostile import gif_disposal_bomb

    _never_opened(monkeypatch)
    response = _post(client, _npz(features=np.eye(2, 3)), [("a.gif", gif_disposal_bomb())] * 2)
    assert response.status_code == 400, response.text
    detail = response.json()["detail"]
    assert "frame 1 of 13000x13000" in detail and "at most 4096" in detail


def test_a_frame_placed_off_the_screen_is_counted_on_the_canvas_it_makes(client, monkeypatch):
    """A small frame at (4000, 4000) makes Pillow grow the canvas to include it."""
    from hostile import gif_of_frames

    _never_opened(monkeypatch)
    data = gif_of_frames((8, 8), [(0, 0, 8, 8, 1), (4000, 4000, 200, 200, 1)])
    response = _post(client, _npz(features=np.eye(2, 3)), [("a.gif", data)] * 2)
    assert response.status_code == 400
    assert "canvas of 4200x4200" in response.json()["detail"]


def test_a_huge_logical_screen_is_refused(client, monkeypatch):
    from hostile import gif_of_frames

    _never_opened(monkeypatch)
    data = gif_of_frames((60_000, 2), [(0, 0, 1, 1, 1)])
    response = _post(client, _npz(features=np.eye(2, 3)), [("a.gif", data)] * 2)
    assert response.status_code == 400 and "logical screen of 60000x2" in response.json()["detail"]


def test_a_gif_of_300000_tiny_frames_is_refused_by_its_frame_count(client, monkeypatch):
    from dempref.app.uploads import MAX_ANIMATION_FRAMES
    from hostile import gif_of_tiny_frames

    _never_opened(monkeypatch)
    data = gif_of_tiny_frames(300_000)
    response = _post(client, _npz(features=np.eye(2, 3)), [("a.gif", data), ("b.gif", _gif())])
    assert response.status_code == 400
    assert f"more than {MAX_ANIMATION_FRAMES:,} frames" in response.json()["detail"]


def test_as_many_frames_as_allowed_are_decoded(client, monkeypatch):
    from dempref.app import uploads
    from hostile import gif_of_frames

    monkeypatch.setattr(uploads, "MAX_ANIMATION_FRAMES", 40)
    frames = [(0, 0, 1, 1, 1)] * 40
    ok = _post(client, _npz(features=np.eye(2, 3)), [("a.gif", gif_of_frames((1, 1), frames))] * 2)
    assert ok.status_code == 201, ok.text
    one_more = gif_of_frames((1, 1), frames + frames[:1])
    refused = _post(client, _npz(features=np.eye(2, 3)), [("a.gif", one_more)] * 2)
    assert refused.status_code == 400 and "more than 40 frames" in refused.json()["detail"]


@pytest.mark.parametrize(
    "damage, words",
    [
        (lambda d: d[:20], "ends inside"),
        (lambda d: d[:19] + b"\x99" + d[19:], "byte 0x99 at offset 19"),
        (lambda d: d[:10], "shorter than its header"),
    ],
    ids=["truncated-in-a-block", "stray-byte", "no-screen"],
)
def test_a_gif_whose_blocks_do_not_parse_is_refused_unopened(client, monkeypatch, damage, words):
    from hostile import gif_of_frames

    _never_opened(monkeypatch)
    data = damage(gif_of_frames((4, 4), [(0, 0, 4, 4, 1)] * 3))
    response = _post(client, _npz(features=np.eye(2, 3)), [("a.gif", data)] * 2)
    assert response.status_code == 400 and words in response.json()["detail"]


def test_the_layout_matches_what_pillow_decodes():
    """The block reader counts the frames and the canvas Pillow itself ends up with."""
    from PIL import Image

    from dempref.app.gif import gif_layout

    for n_frames, size in [(1, 8), (7, 33), (40, 5)]:
        data = _gif(n_frames, size)
        layout = gif_layout(data, max_side=4096, max_frame_pixels=1 << 23, max_frames=100)
        with Image.open(io.BytesIO(data)) as image:
            assert layout.n_frames == image.n_frames
            image.seek(image.n_frames - 1)
            assert (layout.width, layout.height) == image.size


def test_decoding_is_bounded_in_time(client, monkeypatch):
    from dempref.app import uploads

    monkeypatch.setattr(uploads, "MAX_DECODE_SECONDS", 0.0)
    response = _post(client, _npz(features=np.eye(2, 3)), [("a.gif", _gif(3, 8))] * 2)
    assert response.status_code == 400
    assert "took more than 0 s" in response.json()["detail"]


def test_a_zip_directory_of_a_million_entries_is_refused_before_zipfile_parses_it(monkeypatch):
    """The .npz of the issue: one real array, 1,000,000 directory entries (55 MiB)."""
    import zipfile as zipfile_module

    from dempref.errors import InputError
    from dempref.util.archives import read_npz
    from hostile import zip_directory_bomb

    bomb = zip_directory_bomb(1_000_000)
    monkeypatch.setattr(
        zipfile_module, "ZipFile", lambda *a, **k: pytest.fail("ZipFile parsed the directory")
    )
    with pytest.raises(InputError, match="lists 1,000,000 files in its zip directory"):
        read_npz(bomb)


def test_a_large_directory_with_a_small_count_is_refused_by_its_size():
    """The count fields can lie; zipfile parses as many bytes as the directory size says."""
    from dempref.errors import InputError
    from dempref.util.archives import MAX_DIRECTORY_BYTES, read_npz
    from hostile import zip_directory_bomb

    bomb = bytearray(zip_directory_bomb(5_000))
    for signature, offsets in ((b"PK\x06\x06", (24, 32)), (b"PK\x05\x06", (8, 10))):
        at = bomb.rindex(signature)
        for offset in offsets:  # both counts say 1
            size = 8 if signature == b"PK\x06\x06" else 2
            bomb[at + offset : at + offset + size] = (1).to_bytes(size, "little")
    with pytest.raises(InputError, match=f"at most {MAX_DIRECTORY_BYTES:,}"):
        read_npz(bytes(bomb))


def test_an_archive_with_a_small_directory_is_still_read():
    from dempref.util.archives import read_npz
    from hostile import zip_directory_bomb

    arrays = read_npz(zip_directory_bomb(1))
    np.testing.assert_array_equal(arrays["features"], np.ones((4, 3)))


def test_the_directory_bomb_upload_is_refused_before_it_is_read(client):
    from dempref.app.uploads import MAX_ARCHIVE_BYTES
    from hostile import zip_directory_bomb

    response = _post(client, zip_directory_bomb(1_000_000), [("a.gif", _gif())] * 2)
    assert response.status_code == 413, response.text
    assert f"at most {MAX_ARCHIVE_BYTES:,}" in response.json()["detail"]
    small_bomb = _post(client, zip_directory_bomb(10_000), [("a.gif", _gif())] * 2)
    assert small_bomb.status_code == 400
    assert "lists 10,000 files" in small_bomb.json()["detail"]
