from __future__ import annotations

import io
import struct
import zlib

import cv2
import numpy as np
import pytest
from PIL import Image

from app.core.png import PNG_MAGIC, decode_png
from app.errors import ImageDecodeError
from tests.fuzz_inputs import png_chunk

FILTERS = {
    "none": cv2.IMWRITE_PNG_FILTER_NONE,
    "sub": cv2.IMWRITE_PNG_FILTER_SUB,
    "up": cv2.IMWRITE_PNG_FILTER_UP,
    "average": cv2.IMWRITE_PNG_FILTER_AVG,
    "paeth": cv2.IMWRITE_PNG_FILTER_PAETH,
    "adaptive": cv2.IMWRITE_PNG_ALL_FILTERS,
}


def _image(shape: tuple[int, ...], dtype: type, seed: int) -> np.ndarray:
    """Smooth ramps plus noise, so that every filter type has something to predict."""
    rng = np.random.default_rng(seed)
    top = np.iinfo(dtype).max
    ramp = np.add.outer(np.arange(shape[0]), np.arange(shape[1])) * (top // (shape[0] + shape[1]))
    image = ramp.reshape(shape[:2] + (1,) * (len(shape) - 2)) + rng.integers(0, top // 8, shape)
    return np.clip(image, 0, top).astype(dtype)


def _png_with_rows(rows: np.ndarray, filter_bytes: list[int], colour_type: int = 2, interlace: int = 0) -> bytes:
    """A PNG whose rows carry the given filter bytes over unfiltered data (for the decoder's error paths)."""
    height, width = rows.shape[:2]
    header = struct.pack(">IIBBBBB", width, height, 8, colour_type, 0, 0, interlace)
    body = b"".join(bytes([f]) + row.tobytes() for f, row in zip(filter_bytes, rows, strict=True))
    return PNG_MAGIC + png_chunk(b"IHDR", header) + png_chunk(b"IDAT", zlib.compress(body)) + png_chunk(b"IEND", b"")


@pytest.mark.parametrize("filter_name", list(FILTERS))
@pytest.mark.parametrize(
    ("shape", "dtype"),
    [
        pytest.param((37, 53), np.uint8, id="grey8"),
        pytest.param((37, 53, 3), np.uint8, id="rgb8"),
        pytest.param((37, 53, 4), np.uint8, id="rgba8"),
        pytest.param((37, 53), np.uint16, id="grey16"),
        pytest.param((37, 53, 3), np.uint16, id="rgb16"),
        pytest.param((1, 1, 3), np.uint8, id="one-pixel"),
    ],
)
def test_decodes_as_opencv_does(filter_name: str, shape: tuple[int, ...], dtype: type) -> None:
    image = _image(shape, dtype, seed=len(shape) * 10 + len(filter_name))
    ok, encoded = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_FILTER, FILTERS[filter_name]])
    assert ok
    reference = cv2.imdecode(encoded, cv2.IMREAD_UNCHANGED)  # OpenCV's channel order is BGR[A]
    if reference.ndim == 3:
        reference = reference[..., [2, 1, 0, 3][: reference.shape[2]]]
    decoded = decode_png(encoded.tobytes())
    assert decoded is not None and decoded.dtype == dtype
    np.testing.assert_array_equal(decoded, reference)


def test_grey_with_alpha_keeps_both_channels() -> None:
    grey_alpha = _image((20, 30, 2), np.uint8, seed=3)
    buffer = io.BytesIO()
    Image.fromarray(grey_alpha, mode="LA").save(buffer, format="PNG")
    np.testing.assert_array_equal(decode_png(buffer.getvalue()), grey_alpha)


@pytest.mark.parametrize(
    ("make", "why"),
    [
        pytest.param(lambda: Image.fromarray(_image((8, 8, 3), np.uint8, 1)).quantize(16), "palette", id="palette"),
        pytest.param(lambda: Image.fromarray(_image((8, 8), np.uint8, 1) > 100), "1-bit", id="bilevel"),
    ],
)
def test_formats_left_to_opencv(make, why: str) -> None:
    buffer = io.BytesIO()
    make().save(buffer, format="PNG")
    assert decode_png(buffer.getvalue()) is None, why


def test_interlaced_is_left_to_opencv() -> None:
    rows = _image((4, 5, 3), np.uint8, 2)
    assert decode_png(_png_with_rows(rows, [0] * 4, interlace=1)) is None


def test_a_hand_made_file_with_unfiltered_rows_is_its_pixels() -> None:
    rows = _image((5, 7, 3), np.uint8, 4)
    # Filter 0 stores the pixels themselves (each filter type is checked against OpenCV above, where OpenCV writes
    # every row with the one type asked for, and mixes them for "adaptive").
    np.testing.assert_array_equal(decode_png(_png_with_rows(rows, [0] * 5)), rows)


def _damaged(data: bytes, offset: int) -> bytes:
    return data[:offset] + bytes([data[offset] ^ 0xFF]) + data[offset + 1 :]


def _valid() -> bytes:
    return _png_with_rows(_image((6, 6, 3), np.uint8, 5), [0, 1, 2, 3, 4, 0])


@pytest.mark.parametrize(
    ("data", "match"),
    [
        pytest.param(b"GIF89a", "not a PNG", id="not-png"),
        pytest.param(_valid()[:-20], "truncated", id="truncated"),
        pytest.param(_damaged(_valid(), 20), "CRC", id="header-crc"),
        pytest.param(
            _png_with_rows(_image((3, 3, 3), np.uint8, 6), [0, 9, 0]), "row 1 has an unknown filter", id="filter"
        ),
        pytest.param(PNG_MAGIC + png_chunk(b"IEND", b""), "lacks its IHDR", id="no-image"),
    ],
)
def test_damaged_files_are_refused(data: bytes, match: str) -> None:
    with pytest.raises(ImageDecodeError, match=match):
        decode_png(data)


def test_damaged_image_data_is_refused() -> None:
    data = _valid()
    idat = data.index(b"IDAT")
    body_start, length = idat + 4, struct.unpack(">I", data[idat - 4 : idat])[0]
    body = bytearray(data[body_start : body_start + length])
    body[-1] ^= 0xFF  # breaks the zlib stream's Adler-32
    forged = data[: idat - 4] + png_chunk(b"IDAT", bytes(body)) + data[body_start + length + 4 :]
    with pytest.raises(ImageDecodeError, match="could not be inflated"):
        decode_png(forged)


def test_an_ancillary_chunk_with_a_bad_crc_is_skipped() -> None:
    data = _valid()
    text = png_chunk(b"tEXt", b"Comment\x00hello")
    broken = text[:-1] + bytes([text[-1] ^ 0xFF])
    at = data.index(b"IDAT") - 4
    np.testing.assert_array_equal(decode_png(data[:at] + broken + data[at:]), decode_png(data))
