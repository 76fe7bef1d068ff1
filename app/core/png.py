"""A fast path for the PNGs cameras and datasets write: 8- or 16-bit grey, grey + alpha, RGB or RGBA, not
interlaced. Anything else (palettes, 1–4-bit samples, Adam7 interlacing) is left to OpenCV.

Why not OpenCV alone: its libpng inflates with the system zlib, which was 5.5 of the 6–7.5 ms a 640 × 480 Cornell
RGB PNG took to decode, the largest cost of a request around the detection itself. Here the image data goes
through libdeflate (``imagecodecs.deflate_decode``, already a dependency: 2.1 ms for the same stream) and the
five PNG row filters are undone by a compiled loop (:mod:`app.core.compiled`). The critical chunks' CRCs and the
zlib stream's Adler-32 are checked, as libpng does; a file that fails them is refused, never half-decoded.
"""

from __future__ import annotations

import struct
import zlib

import imagecodecs
import numpy as np
from numpy.typing import NDArray

from app.core.compiled import jit
from app.errors import ImageDecodeError

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
#: Channels per colour type that the fast path decodes (PNG spec 11.2.2): grey, RGB, grey + alpha, RGBA.
_CHANNELS = {0: 1, 2: 3, 4: 2, 6: 4}


def decode_png(data: bytes) -> NDArray[np.uint8] | NDArray[np.uint16] | None:
    """The image of PNG ``data`` in the file's channel order — (H, W) grey, (H, W, 2) grey + alpha, (H, W, 3) RGB
    or (H, W, 4) RGBA, uint8 or native uint16 — or ``None`` when the fast path does not cover the file's format.

    Raises :class:`ImageDecodeError` for a damaged file (bad chunk CRC, truncated, bad filter byte)."""
    if not data.startswith(PNG_MAGIC):
        raise ImageDecodeError("not a PNG")
    header, idat = _chunks(data)
    width, height, bit_depth, colour_type, _, _, interlace = struct.unpack(">IIBBBBB", header)
    if colour_type not in _CHANNELS or bit_depth not in (8, 16) or interlace != 0 or width == 0 or height == 0:
        return None
    channels = _CHANNELS[colour_type]
    pixel_bytes = channels * bit_depth // 8
    stride = width * pixel_bytes
    expected = height * (stride + 1)
    try:
        raw = imagecodecs.deflate_decode(idat, out=expected)  # zlib stream: header and Adler-32 are checked
    except Exception as exc:  # imagecodecs raises its DeflateError for any bad stream
        raise ImageDecodeError(f"PNG image data could not be inflated: {exc}") from exc
    if len(raw) != expected:
        raise ImageDecodeError(f"PNG image data holds {len(raw)} bytes, {expected} expected for {width}x{height}")
    rows = np.empty((height, stride), dtype=np.uint8)
    bad_row = _unfilter(np.frombuffer(raw, dtype=np.uint8), pixel_bytes, rows)
    if bad_row >= 0:
        raise ImageDecodeError(f"PNG row {bad_row} has an unknown filter type")
    image: NDArray = rows
    if bit_depth == 16:
        image = rows.view(">u2").astype(np.uint16)
    shape = (height, width) if channels == 1 else (height, width, channels)
    return image.reshape(shape)


def _chunks(data: bytes) -> tuple[bytes, bytes]:
    """The IHDR payload and the concatenated IDAT payloads, every critical chunk's CRC checked."""
    position, header, parts = len(PNG_MAGIC), b"", []
    while True:
        if position + 12 > len(data):
            raise ImageDecodeError("PNG is truncated (no IEND chunk)")
        (length,) = struct.unpack_from(">I", data, position)
        kind = data[position + 4 : position + 8]
        end = position + 8 + length
        if end + 4 > len(data):
            raise ImageDecodeError(f"PNG is truncated inside a {kind!r} chunk")
        (crc,) = struct.unpack_from(">I", data, end)
        critical = kind[:1].isupper()  # an ancillary chunk with a bad CRC is skipped, as libpng does
        if critical and zlib.crc32(data[position + 4 : end]) != crc:
            raise ImageDecodeError(f"PNG {kind!r} chunk fails its CRC check")
        if kind == b"IHDR":
            header = data[position + 8 : end]
        elif kind == b"IDAT":
            parts.append(data[position + 8 : end])
        elif kind == b"IEND":
            break
        position = end + 4
    if len(header) != 13 or not parts:
        raise ImageDecodeError("PNG lacks its IHDR or IDAT chunks")
    return header, b"".join(parts)


@jit
def _unfilter(raw: NDArray[np.uint8], pixel_bytes: int, rows: NDArray[np.uint8]) -> int:
    """Undo the per-row filters (PNG spec 9.2) of ``raw`` (each row: filter byte + bytes) into ``rows`` (H, stride);
    returns −1, or the first row with an unknown filter type. One loop per filter type, so that the inner loops
    carry no branch on it."""
    height, stride = rows.shape
    for y in range(height):
        start = y * (stride + 1) + 1
        kind = raw[start - 1]
        row = rows[y]
        line = raw[start : start + stride]
        first = min(pixel_bytes, stride)
        if kind == 0 or (kind == 2 and y == 0):  # none; "up" on the first row adds zeros
            row[:] = line
        elif kind == 1 or (kind == 4 and y == 0):  # sub; Paeth on the first row picks the left byte
            for channel in range(first):  # one running sum per byte of a pixel, carried in a register
                total = np.uint8(0)
                for x in range(channel, stride, pixel_bytes):
                    total = np.uint8(total + line[x])
                    row[x] = total
        elif kind == 2:
            up = rows[y - 1]
            for x in range(stride):
                row[x] = (line[x] + up[x]) & 0xFF
        elif kind == 3:  # average of left and up
            for x in range(stride):
                left = np.int32(row[x - pixel_bytes]) if x >= pixel_bytes else np.int32(0)
                above = np.int32(rows[y - 1, x]) if y > 0 else np.int32(0)
                row[x] = (np.int32(line[x]) + ((left + above) >> 1)) & 0xFF
        elif kind == 4:  # Paeth, y > 0
            up = rows[y - 1]
            for x in range(first):
                row[x] = (line[x] + up[x]) & 0xFF  # left and upper-left are 0: the predictor is "up"
            for x in range(first, stride):
                a, b, c = np.int32(row[x - pixel_bytes]), np.int32(up[x]), np.int32(up[x - pixel_bytes])
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                predictor = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                row[x] = (np.int32(line[x]) + predictor) & 0xFF
        else:
            return y
    return -1
