"""Frames of a rendered trajectory as files (PNG, GIF, MP4) and as bytes for the app.

:func:`write_frames` writes the files of ``dempref render``. For the browser
app, :func:`subsample` shortens long animations, :func:`strip` encodes every
frame in one JPEG grid (a *strip*, which the browser draws frame by frame on
a canvas, so two options play, pause and replay in step), and :func:`gif`
and :func:`mp4` encode downloads and the terminal mode's animations.

The two GIF and MP4 encodings differ: the files of :func:`write_frames` give
every GIF frame its own palette and pad MP4 frames to a multiple of 16 pixels;
:func:`gif` shares one palette between the frames (smaller and faster) and
:func:`mp4` crops frames to even sizes. Frames come from ``Domain.render``.
"""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dempref.errors import DependencyNotInstalled, InputError

FORMATS = (".png", ".gif", ".mp4")
"""File types :func:`write_frames` writes."""

MAX_FRAMES = 120
"""Animations longer than this are subsampled (the fps is lowered to keep the duration)."""

FRAME_WIDTH = 360
"""Width in pixels of a strip frame (height keeps the aspect ratio)."""


def subsample(frames: Sequence[np.ndarray], duration: float) -> tuple[list[np.ndarray], float]:
    """At most :data:`MAX_FRAMES` of ``frames`` and the fps that plays them in ``duration``
    seconds of real time (the first frame at 0 s, the last at ``duration``)."""
    frames = list(frames)
    if not frames:
        raise ValueError("an animation needs at least one frame")
    step = max(1, int(np.ceil(len(frames) / MAX_FRAMES)))
    kept = frames[::step]
    fps = (len(kept) - 1) / duration if duration > 0 and len(kept) > 1 else 10.0
    return kept, float(min(max(fps, 1.0), 60.0))


def strip(frames: Sequence[np.ndarray], fps: float, *, quality: int = 75) -> tuple[bytes, dict]:
    """Encode frames ``(H, W, 3)`` uint8 as one JPEG grid; returns ``(bytes, meta)``.

    ``meta`` holds ``n_frames``, ``columns``, ``frame_width``, ``frame_height``, ``fps``.
    """
    try:
        from PIL import Image
    except ImportError:
        raise DependencyNotInstalled("pillow", "app") from None
    first = Image.fromarray(np.asarray(frames[0], dtype=np.uint8))
    width = min(FRAME_WIDTH, first.width)
    height = max(1, round(first.height * width / first.width))
    columns = int(np.ceil(np.sqrt(len(frames))))
    rows = int(np.ceil(len(frames) / columns))
    sheet = Image.new("RGB", (columns * width, rows * height), (255, 255, 255))
    for i, frame in enumerate(frames):
        image = Image.fromarray(np.asarray(frame, dtype=np.uint8)).convert("RGB")
        if image.size != (width, height):
            image = image.resize((width, height), Image.BILINEAR)
        sheet.paste(image, ((i % columns) * width, (i // columns) * height))
    out = io.BytesIO()
    sheet.save(out, format="JPEG", quality=quality)
    meta = {
        "n_frames": len(frames),
        "columns": columns,
        "frame_width": width,
        "frame_height": height,
        "fps": fps,
    }
    return out.getvalue(), meta


def gif(frames: Sequence[np.ndarray], fps: float) -> bytes:
    """Encode frames as a looping GIF."""
    try:
        from PIL import Image
    except ImportError:
        raise DependencyNotInstalled("pillow", "app") from None
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)).convert("RGB") for f in frames]
    # One shared adaptive palette, from a few frames: much faster than one per frame.
    picks = images[:: max(1, len(images) // 4)][:5]
    montage = Image.new("RGB", (picks[0].width, picks[0].height * len(picks)))
    for k, im in enumerate(picks):
        montage.paste(im.resize(picks[0].size), (0, k * picks[0].height))
    palette = montage.quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    quantized = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    out = io.BytesIO()
    quantized[0].save(
        out,
        format="GIF",
        save_all=True,
        append_images=quantized[1:],
        duration=max(20, round(1000 / fps)),
        loop=0,
    )
    return out.getvalue()


def mp4(frames: Sequence[np.ndarray], fps: float) -> bytes:
    """Encode frames as an H.264 MP4 (needs ``imageio`` with ``imageio-ffmpeg``)."""
    try:
        import imageio.v3 as iio
    except ImportError:
        raise DependencyNotInstalled("imageio", "app") from None
    even = [
        np.asarray(f, dtype=np.uint8)[: f.shape[0] // 2 * 2, : f.shape[1] // 2 * 2] for f in frames
    ]
    return iio.imwrite("<bytes>", even, extension=".mp4", fps=fps, macro_block_size=1)


def write_frames(frames: Sequence[np.ndarray], path: str | os.PathLike, *, fps: float) -> Path:
    """Write RGB frames ``(H, W, 3)`` uint8 to ``path``.

    ``.png`` keeps the last frame (where the whole trajectory has been drawn),
    ``.gif`` and ``.mp4`` the animation at ``fps`` frames per second.

    Raises:
        InputError: for no frames or an unknown file extension.
        DependencyNotInstalled: if imageio (or imageio-ffmpeg for MP4) is missing.
    """
    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise InputError(f"output must end in {', '.join(FORMATS)}; got {str(out)!r}.")
    if not len(frames):
        raise InputError("there are no frames to write.")
    try:
        import imageio.v3 as iio
    except ImportError:
        raise DependencyNotInstalled("imageio", "domains") from None
    out.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".png":
        iio.imwrite(out, np.asarray(frames[-1]))
    elif suffix == ".gif":
        iio.imwrite(out, np.stack(frames), duration=1000.0 / fps, loop=0)
    else:
        try:
            import imageio_ffmpeg  # noqa: F401 - the MP4 writer imageio uses
        except ImportError:
            raise DependencyNotInstalled("imageio-ffmpeg", "domains") from None
        # H.264 players want sizes divisible by 16: pad with the edge colour.
        height, width = frames[0].shape[:2]
        pad = ((0, -height % 16), (0, -width % 16), (0, 0))
        padded = np.stack([np.pad(np.asarray(f), pad, mode="edge") for f in frames])
        iio.imwrite(out, padded, fps=fps, codec="libx264", plugin="FFMPEG")
    return out
