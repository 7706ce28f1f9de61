"""Writing frames of a rendered trajectory to PNG, GIF or MP4 files."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dempref.errors import DependencyNotInstalled, InputError

FORMATS = (".png", ".gif", ".mp4")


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
