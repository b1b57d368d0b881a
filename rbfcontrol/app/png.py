"""PNG files of the figures' pixels (:func:`write_png`): an 8-bit RGB image, rows unfiltered, zlib at level 1.

Pillow's encoder (matplotlib's ``savefig``) chooses a filter for every row: 45-60 ms a figure of 1080×1020
pixels here, whatever the zlib level, against 18 ms for the same pixels unfiltered, in files of the same size
(plots are mostly flat colour, which zlib compresses well without the filters). The format: the signature, then
``IHDR``, ``pHYs`` (the resolution), ``IDAT`` (the zlib stream of the rows, each after its filter byte 0) and
``IEND``, each chunk with its length and CRC-32 (ISO/IEC 15948, sections 5 and 11).
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
import numpy.typing as npt

SIGNATURE = b"\x89PNG\r\n\x1a\n"
ZLIB_LEVEL = 1
INCH_M = 0.0254  # [m]


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_bytes(rgb: npt.NDArray[np.uint8], dpi: float) -> bytes:
    """The PNG file of the image ``rgb`` (height, width, 3) at ``dpi`` [1/in]."""
    height, width, channels = rgb.shape
    if channels != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"an 8-bit RGB image is (height, width, 3) uint8, got {rgb.shape} {rgb.dtype}")
    rows = np.empty((height, 1 + 3 * width), dtype=np.uint8)  # filter byte 0 (none), then the row's pixels
    rows[:, 0] = 0
    for channel in range(3):  # a channel at a time: rgb views RGBA pixels, and copied in one go it moves 3 bytes a
        rows[:, 1 + channel::3] = rgb[:, :, channel]  # step (22 ms a figure of 1080×1020 here, the channels 7 ms)
    per_metre = round(dpi / INCH_M)
    return (SIGNATURE
            + _chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))  # 8 bits, RGB, no interlace
            + _chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1))  # unit 1: the metre
            + _chunk(b"IDAT", zlib.compress(rows.tobytes(), ZLIB_LEVEL))
            + _chunk(b"IEND", b""))


def write_png(path: Path, rgb: npt.NDArray[np.uint8], dpi: float) -> Path:
    """Write :func:`png_bytes` to ``path``; returns it."""
    path.write_bytes(png_bytes(rgb, dpi))
    return path
