"""Uploaded trajectory sets: an ``.npz`` of features with one GIF or video per trajectory.

Everything is bounded before it is decoded. The archive is refused unread if
it is larger than the largest set could be, and its headers are read first
(:func:`dempref.util.archives.read_npz`: the zip directory's size from its end
record, then each array's shape): a shape over the limits is refused before a
byte is inflated. An animation's type is read from its bytes, not its name.
A GIF's block structure is read first (:func:`~dempref.app.gif.gif_layout`: the logical
screen, every frame's declared size and position, the number of frames), so
that a frame that would make Pillow allocate more than the limits, or more
frames than :data:`MAX_ANIMATION_FRAMES`, is refused before Pillow opens the
file; a video's size and length come from its container's header. Frames are
then decoded one at a time, each counted against a pixel budget, within
:data:`MAX_DECODE_SECONDS` for the whole upload, and only small copies of the
frames the strip keeps are held, so the memory of an upload does not grow
with its length.
"""

from __future__ import annotations

import io
import secrets
import time
from collections.abc import Iterator
from pathlib import PurePath

import numpy as np

from dempref.app.errors import BadRequest, TooLarge
from dempref.app.gif import gif_layout
from dempref.app.store import Store
from dempref.errors import DependencyNotInstalled, InputError
from dempref.queries.sets import QuerySet
from dempref.util import media
from dempref.util.archives import Member, read_npz

MAX_TRAJECTORIES = 999
"""Most trajectories of one set (the multipart parser takes at most 1000 files, one of
them the features)."""

MAX_FEATURES = 100
"""Most features ``d`` of one set."""

MAX_SIDE = 4096
"""Largest width or height of an animation's frames (pixels)."""

MAX_FRAME_PIXELS = 1 << 23
"""Most pixels of one frame (3840 x 2160 fits)."""

MAX_ANIMATION_PIXELS = 1 << 27
"""Most pixels decoded over all frames of one animation (about 440 frames of 640 x 480)."""

MAX_UPLOAD_PIXELS = 1 << 30
"""Most pixels decoded over all animations of one upload."""

MAX_ANIMATION_FRAMES = 3000
"""Most frames of one animation (two minutes at 25 frames per second). A GIF of 300,000
frames of 1 x 1 pixels is within the pixel budget but took Pillow three minutes."""

MAX_DECODE_SECONDS = 60.0
"""Longest the animations of one upload may take to decode (seconds)."""

MAX_FEATURES_BYTES = MAX_TRAJECTORIES * MAX_FEATURES * 8 + (1 << 16)
"""Most bytes the arrays of the features archive may decode to."""

MAX_ARCHIVE_BYTES = MAX_FEATURES_BYTES + (1 << 18)
"""Largest features archive accepted (bytes): the arrays, their headers and the zip
records around them. A larger file is refused before it is read into memory."""

MEDIA_TYPES = {".gif": "image/gif", ".mp4": "video/mp4", ".webm": "video/webm"}
"""Accepted file name extensions and the type their bytes must have."""

_SIGNATURES = ((b"GIF87a", "image/gif"), (b"GIF89a", "image/gif"))


def sniff(data: bytes) -> str | None:
    """The media type of ``data`` by its first bytes (GIF, MP4/QuickTime, WebM), or ``None``."""
    for signature, media_type in _SIGNATURES:
        if data.startswith(signature):
            return media_type
    if data[4:8] == b"ftyp":
        return "video/mp4"
    if data.startswith(b"\x1a\x45\xdf\xa3"):  # EBML: WebM and Matroska
        return "video/webm"
    return None


class PixelBudget:
    """Pixels still allowed, per animation and over the whole upload, and the time left
    to decode them.

    Args:
        total: pixels allowed over the whole upload.
        seconds: time allowed to decode the whole upload (default
            :data:`MAX_DECODE_SECONDS`).
    """

    def __init__(self, total: int, seconds: float | None = None) -> None:
        self.total = total
        self.animation = 0
        self.seconds = MAX_DECODE_SECONDS if seconds is None else seconds
        self.deadline = time.monotonic() + self.seconds

    def start(self) -> None:
        """A new animation begins."""
        self.animation = MAX_ANIMATION_PIXELS

    def check(self, width: int, height: int, what: str, n_frames: int = 1) -> None:
        """Refuse ``n_frames`` frames of ``width x height`` that would not fit.

        Raises:
            BadRequest: the frames are too large, or the animation or upload is over budget.
        """
        if width > MAX_SIDE or height > MAX_SIDE or width * height > MAX_FRAME_PIXELS:
            raise BadRequest(
                f"{what} has frames of {width}x{height}; at most {MAX_SIDE} pixels a side and "
                f"{MAX_FRAME_PIXELS:,} a frame are accepted. Scale it down."
            )
        pixels = width * height * n_frames
        if pixels > self.animation:
            raise BadRequest(
                f"{what} decodes to more than {MAX_ANIMATION_PIXELS:,} pixels over its frames; "
                "shorten it, lower its frame rate or scale it down."
            )
        if pixels > self.total:
            raise BadRequest(
                f"the animations of this upload decode to more than {MAX_UPLOAD_PIXELS:,} "
                "pixels together; upload shorter or smaller animations."
            )

    def take(self, width: int, height: int, what: str) -> None:
        """Count one frame of ``width x height``, before it is decoded (see :meth:`check`).

        Raises:
            BadRequest: as :meth:`check`, or the upload's decoding time is up.
        """
        self.check(width, height, what)
        if time.monotonic() > self.deadline:
            raise BadRequest(
                f"decoding the animations of this upload took more than {self.seconds:.0f} s "
                f"(stopped at {what}); upload shorter or smaller animations."
            )
        self.animation -= width * height
        self.total -= width * height


def store_trajectory_set(
    store: Store, features_npz: bytes, files: list[tuple[str, bytes]], names: str | None
) -> str:
    """Validate and store an uploaded set; returns its id.

    Args:
        store: the database.
        features_npz: an ``.npz`` holding ``features`` ``(N, d)`` (and optionally ``names``).
        files: ``N`` ``(filename, bytes)`` animations, in the order of the features.
        names: optional comma-separated feature names (else the archive's ``names``).

    Raises:
        BadRequest: on any malformed part.
    """
    check_archive_size(len(features_npz))
    try:
        arrays = read_npz(
            features_npz,
            label="`features`",
            max_bytes=MAX_FEATURES_BYTES,
            check=_check_members,
        )
        stored_names = arrays["names"].tolist() if "names" in arrays else None
        query_set = QuerySet.from_features(arrays["features"], names=stored_names)
    except InputError as exc:
        raise BadRequest(str(exc)) from None
    n = len(query_set.features)
    if names:
        listed = [part.strip() for part in names.split(",")]
        if len(listed) != query_set.d:
            raise BadRequest(f"`names` must list d = {query_set.d} names; got {len(listed)}.")
        stored_names = listed
    if len(files) != n:
        raise BadRequest(f"upload one animation per trajectory: {n} expected, got {len(files)}.")
    media_types = [_media_type(idx, filename, data) for idx, (filename, data) in enumerate(files)]
    budget = PixelBudget(MAX_UPLOAD_PIXELS)
    rows = []
    for idx, ((filename, data), media_type) in enumerate(zip(files, media_types, strict=True)):
        what = f"animation {idx} ({filename!r})"
        budget.start()
        kept, fps, n_frames = _strip_frames(_frames(data, media_type, budget, what), what)
        strip, meta = media.strip(*media.subsample(kept, (n_frames - 1) / fps))
        rows.append((idx, "strip", strip, meta))
        rows.append((idx, "original", data, {"content_type": media_type}))
    set_id = secrets.token_hex(8)
    buffer = io.BytesIO()
    np.save(buffer, query_set.features, allow_pickle=False)
    store.put_trajectory_set(set_id, buffer.getvalue(), stored_names, rows)
    return set_id


def check_archive_size(n_bytes: int) -> None:
    """Refuse a features archive of ``n_bytes`` larger than any acceptable set's.

    Raises:
        TooLarge: the archive is over :data:`MAX_ARCHIVE_BYTES` (413).
    """
    if n_bytes > MAX_ARCHIVE_BYTES:
        raise TooLarge(
            f"`features` is {n_bytes:,} bytes; an .npz of at most {MAX_TRAJECTORIES} x "
            f"{MAX_FEATURES} features takes at most {MAX_ARCHIVE_BYTES:,}."
        )


def _check_members(members: dict[str, Member]) -> None:
    """Refuse from the headers alone: no ``features``, the wrong rank, or too large."""
    if "features" not in members:
        raise InputError(
            f"the .npz must hold an array 'features' (N, d); it holds {sorted(members)}."
        )
    shape = members["features"].shape
    if len(shape) != 2:
        raise InputError(f"`features` must be a 2-D array (N, d); its header says shape {shape}.")
    if not 1 <= shape[0] <= MAX_TRAJECTORIES or not 1 <= shape[1] <= MAX_FEATURES:
        raise InputError(
            f"`features` has shape {shape}; at most {MAX_TRAJECTORIES} trajectories and "
            f"{MAX_FEATURES} features are accepted (at least one of each)."
        )


def _media_type(idx: int, filename: str, data: bytes) -> str:
    extension = PurePath(filename).suffix.lower()
    if extension not in MEDIA_TYPES:
        raise BadRequest(f"animation {idx} ({filename!r}) must be one of {', '.join(MEDIA_TYPES)}.")
    found = sniff(data)
    if found is None:
        raise BadRequest(
            f"animation {idx} ({filename!r}) is not a GIF, MP4 or WebM file by its contents."
        )
    if found != MEDIA_TYPES[extension]:
        right = next(ext for ext, kind in MEDIA_TYPES.items() if kind == found)
        raise BadRequest(
            f"animation {idx} ({filename!r}) holds {found.split('/')[1].upper()} data, not "
            f"{extension[1:].upper()}; name it {right}."
        )
    return found


def _frames(
    data: bytes, media_type: str, budget: PixelBudget, what: str
) -> Iterator[tuple[np.ndarray, float]]:
    """Frames ``(H, W, 3)`` uint8 with their durations (s), one at a time.

    Any failure of a decoder on these bytes is a :class:`BadRequest`: the
    decoders raise a dozen exception types on damaged input, and none of
    their messages (temporary paths, ffmpeg's log) helps the person.
    """
    frames = _gif_frames if media_type == "image/gif" else _video_frames
    try:
        yield from frames(data, budget, what)
    except BadRequest:
        raise
    except DependencyNotInstalled:
        raise
    except Exception:  # noqa: BLE001 - see the docstring
        kind = media_type.split("/")[1].upper()
        raise BadRequest(f"{what} cannot be decoded as {kind}; is the file complete?") from None


def _gif_frames(data: bytes, budget: PixelBudget, what: str) -> Iterator[tuple[np.ndarray, float]]:
    layout = gif_layout(
        data,
        what,
        max_side=MAX_SIDE,
        max_frame_pixels=MAX_FRAME_PIXELS,
        max_frames=MAX_ANIMATION_FRAMES,
    )
    if not layout.n_frames:
        raise BadRequest(f"{what} has no frames.")
    # Pillow composes every frame on the whole canvas: that is what each one costs.
    budget.check(layout.width, layout.height, what, layout.n_frames)
    try:
        from PIL import Image
    except ImportError:
        raise DependencyNotInstalled("pillow", "app") from None
    with Image.open(io.BytesIO(data), formats=["GIF"]) as image:
        for index in range(layout.n_frames):  # never a frame the layout did not check
            try:
                image.seek(index)
            except EOFError:
                return
            budget.take(image.width, image.height, what)
            duration = float(image.info.get("duration") or 100) / 1000
            yield np.asarray(image.convert("RGB")), duration


def _video_frames(
    data: bytes, budget: PixelBudget, what: str
) -> Iterator[tuple[np.ndarray, float]]:
    try:
        import imageio.v3 as iio
    except ImportError:
        raise DependencyNotInstalled("imageio", "app") from None
    extension = ".webm" if data.startswith(b"\x1a\x45\xdf\xa3") else ".mp4"
    meta = iio.immeta(data, extension=extension)
    width, height = (int(n) for n in meta["size"])
    fps = float(meta.get("fps") or 10.0)
    # The container's header gives the size and length: refuse before ffmpeg decodes.
    n_expected = int(float(meta.get("duration") or 0.0) * fps)
    _check_frame_count(n_expected, what)
    budget.check(width, height, what, max(1, n_expected))
    for n_frames, frame in enumerate(iio.imiter(data, extension=extension), start=1):
        _check_frame_count(n_frames, what)
        budget.take(width, height, what)
        yield np.asarray(frame), 1.0 / fps


def _check_frame_count(n_frames: int, what: str) -> None:
    if n_frames > MAX_ANIMATION_FRAMES:
        raise BadRequest(
            f"{what} has more than {MAX_ANIMATION_FRAMES:,} frames; shorten it or lower its "
            "frame rate."
        )


def _strip_frames(
    frames: Iterator[tuple[np.ndarray, float]], what: str
) -> tuple[list[np.ndarray], float, int]:
    """Small copies of evenly spaced frames, at most ``media.MAX_FRAMES + 1``, kept while
    streaming: when too many are held, every other one is dropped and the stride doubles.

    Returns:
        The kept frames, the animation's fps and its number of frames.
    """
    kept: list[np.ndarray] = []
    stride, n_frames, seconds = 1, 0, 0.0
    for frame, duration in frames:
        if n_frames % stride == 0:
            kept.append(_small(frame))
            if len(kept) > media.MAX_FRAMES + 1:
                kept, stride = kept[::2], stride * 2
        n_frames += 1
        seconds += duration
    if not n_frames:
        raise BadRequest(f"{what} has no frames.")
    fps = n_frames / seconds if seconds > 0 else 10.0
    return kept, fps, n_frames


SMALL_HEIGHT = 480
"""Tallest kept frame: with :data:`media.FRAME_WIDTH` the box every kept frame fits in."""


def _small(frame: np.ndarray) -> np.ndarray:
    """``frame`` as ``(H, W, 3)`` uint8 within ``media.FRAME_WIDTH x SMALL_HEIGHT``
    (the aspect ratio kept), so the frames held do not grow with the upload's size."""
    from PIL import Image

    array = np.asarray(frame)
    if array.ndim == 2:
        array = np.stack([array] * 3, axis=-1)
    image = Image.fromarray(np.ascontiguousarray(array[..., :3], dtype=np.uint8))
    scale = min(1.0, media.FRAME_WIDTH / image.width, SMALL_HEIGHT / image.height)
    if scale < 1.0:
        size = (max(1, round(image.width * scale)), max(1, round(image.height * scale)))
        image = image.resize(size, Image.BILINEAR)
    return np.asarray(image)
