"""A GIF's block structure, read without decoding a pixel: what Pillow will allocate.

Pillow composes every frame of a GIF on a canvas: the logical screen, grown
to reach every frame's extent (its position plus its size). It allocates that
canvas, and for disposal 2 the frame's extent, when it *seeks* to a frame,
before a caller can look at the frame's size: an 85-byte GIF whose second
frame declares 13,000 x 13,000 made it allocate 640 MiB. :func:`gif_layout`
reads the blocks of the GIF89a specification (the logical screen descriptor,
then extensions and image descriptors up to the trailer, skipping every data
sub-block) and gives the canvas, the number of frames and the largest frame,
so that the caller can refuse before Pillow opens the file.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from dempref.app.errors import BadRequest


@dataclass(frozen=True)
class GifLayout:
    """What a GIF's blocks declare, before any pixel is decoded.

    Attributes:
        width, height: the canvas Pillow composes the frames on: the logical screen,
            grown to every frame's extent (its position plus its size).
        n_frames: the number of image descriptors (frames).
        largest_frame: the most pixels one frame declares.
    """

    width: int
    height: int
    n_frames: int
    largest_frame: int


def gif_layout(
    data: bytes,
    what: str = "the GIF",
    *,
    max_side: int,
    max_frame_pixels: int,
    max_frames: int,
) -> GifLayout:
    """Read a GIF's block structure (GIF89a specification): the logical screen descriptor,
    then extensions and image descriptors up to the trailer, skipping every data
    sub-block. No pixel is decoded and nothing is allocated with the sizes read.

    A frame (or the canvas it grows) over ``max_side`` pixels a side or
    ``max_frame_pixels`` pixels, or a frame more than ``max_frames``, is refused as
    soon as it is read. The structure is read strictly: a byte that
    starts no block, or a file that ends inside a block, is refused (Pillow would skip
    or guess; what it would then decode has not been checked).

    Raises:
        BadRequest: the file is not a well-formed GIF, a frame or the canvas is over
            the limits, or it has too many frames.
    """
    size = len(data)

    def malformed(reason: str) -> BadRequest:
        return BadRequest(f"{what} is not a well-formed GIF ({reason}); is the file complete?")

    def skip_sub_blocks(pos: int) -> int:
        while True:
            if pos >= size:
                raise malformed("it ends inside a block")
            length = data[pos]
            pos += 1 + length
            if length == 0:
                return pos

    def check_side(width: int, height: int, kind: str) -> None:
        if width > max_side or height > max_side or width * height > max_frame_pixels:
            raise BadRequest(
                f"{what} declares {kind} {width}x{height}; at most {max_side} pixels a side "
                f"and {max_frame_pixels:,} a frame are accepted. Scale it down."
            )

    if size < 13:
        raise malformed("it is shorter than its header")
    width, height, flags = struct.unpack_from("<HHB", data, 6)
    check_side(width, height, "a logical screen of")
    pos = 13 + (3 << ((flags & 7) + 1) if flags & 0x80 else 0)
    n_frames = largest = 0
    while pos < size:  # the end of the file ends the frames, as the trailer does
        block = data[pos]
        pos += 1
        if block == 0x3B:  # trailer
            break
        if block == 0x21:  # extension: a label, then data sub-blocks
            pos = skip_sub_blocks(pos + 1)
        elif block == 0x2C:  # image descriptor
            if pos + 9 > size:
                raise malformed("it ends inside an image descriptor")
            left, top, frame_width, frame_height, frame_flags = struct.unpack_from(
                "<4HB", data, pos
            )
            check_side(frame_width, frame_height, f"frame {n_frames} of")
            width, height = max(width, left + frame_width), max(height, top + frame_height)
            check_side(width, height, f"frame {n_frames} at ({left}, {top}), on a canvas of")
            pos += 9
            if frame_flags & 0x80:  # local colour table
                pos += 3 << ((frame_flags & 7) + 1)
            pos = skip_sub_blocks(pos + 1)  # the LZW code size, then the image data
            n_frames += 1
            largest = max(largest, frame_width * frame_height)
            if n_frames > max_frames:
                raise BadRequest(
                    f"{what} has more than {max_frames:,} frames; shorten it or "
                    "lower its frame rate."
                )
        else:
            raise malformed(f"byte 0x{block:02x} at offset {pos - 1} starts no GIF block")
    return GifLayout(width, height, n_frames, largest)
