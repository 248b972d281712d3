"""Image dimensions from the PNG or JPEG header, before anything decodes the pixels (pure).

A 16000×12000 PNG decodes into ~0.6 GB of BGR (and OpenCV's own limit is 2^30 pixels), so
sizes are checked from the first bytes of the file: PNG's IHDR chunk, JPEG's start-of-frame
marker.
"""

from __future__ import annotations

import struct
from typing import BinaryIO

MAX_SIDE_PX = 8192
MAX_PIXELS = 7680 * 4320  # 8K UHD: ~100 MB as BGR
_PNG = b"\x89PNG\r\n\x1a\n"
# start-of-frame markers (baseline, progressive, lossless, ...); not DHT, JPG, DAC
_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


def image_size(f: BinaryIO) -> tuple[int, int] | None:
    """(width, height) of a PNG or JPEG stream, or None when the header is not one."""
    head = f.read(24)
    if head.startswith(_PNG) and head[12:16] == b"IHDR":
        return struct.unpack(">II", head[16:24])
    if not head.startswith(b"\xff\xd8"):
        return None
    f.seek(2)
    while True:
        marker = f.read(2)
        if len(marker) < 2 or marker[0] != 0xFF:
            return None
        if marker[1] in (0xD8, 0x01) or 0xD0 <= marker[1] <= 0xD7:  # no length field
            continue
        length = f.read(2)
        if len(length) < 2:
            return None
        (n,) = struct.unpack(">H", length)
        if marker[1] in _SOF:
            sof = f.read(5)
            if len(sof) < 5:
                return None
            height, width = struct.unpack(">HH", sof[1:5])
            return width, height
        if n < 2:
            return None
        f.seek(n - 2, 1)


def size_problem(width: int, height: int) -> str | None:
    """Why an image of this size is refused, or None."""
    if not (1 <= width <= MAX_SIDE_PX and 1 <= height <= MAX_SIDE_PX) or (
            width * height > MAX_PIXELS):
        return (f"{width}x{height} px is beyond the {MAX_SIDE_PX} px a side and "
                f"{MAX_PIXELS / 1e6:.1f} MP this reads")
    return None
