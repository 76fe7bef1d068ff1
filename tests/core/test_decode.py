from __future__ import annotations

import io

import cv2
import numpy as np
import pytest
import tifffile

from app.core.decode import decode_depth, decode_mask, decode_rgb, sniff_format
from app.core.rgbd import range_to_depth
from app.errors import FrameDtypeError, FrameShapeError, ImageDecodeError, IntrinsicsError
from tests.factories import KINECT


def _png(array: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", array)
    assert ok
    return buf.tobytes()


def _npy(array: np.ndarray) -> bytes:
    out = io.BytesIO()
    np.save(out, array)
    return out.getvalue()


def _tiff(array: np.ndarray, **kwargs) -> bytes:
    out = io.BytesIO()
    tifffile.imwrite(out, array, **kwargs)
    return out.getvalue()


DEPTH_M = np.linspace(0.5, 1.5, 48 * 64, dtype=np.float32).reshape(48, 64)


@pytest.mark.parametrize(
    ("encoded", "depth_scale", "expected"),
    [
        pytest.param(
            _png(np.round(DEPTH_M * 1000).astype(np.uint16)),
            0.001,
            np.round(DEPTH_M * 1000) / 1000,
            id="png16-mm",
        ),
        pytest.param(
            _png(np.round(DEPTH_M * 4000).astype(np.uint16)),
            0.00025,
            np.round(DEPTH_M * 4000) / 4000,
            id="png16-quarter-mm",
        ),
        pytest.param(_tiff(DEPTH_M), 0.001, DEPTH_M, id="tiff-float"),
        pytest.param(_tiff(DEPTH_M, compression="lzw"), 0.001, DEPTH_M, id="tiff-lzw"),
        pytest.param(_npy(DEPTH_M.astype(np.float64)), 0.001, DEPTH_M, id="npy-float"),
        pytest.param(
            _npy(np.round(DEPTH_M * 1000).astype(np.int32)),
            0.001,
            np.round(DEPTH_M * 1000) / 1000,
            id="npy-int",
        ),
        pytest.param(_npy(DEPTH_M[..., None]), 0.001, DEPTH_M, id="npy-single-channel"),
    ],
)
def test_decode_depth(encoded: bytes, depth_scale: float, expected: np.ndarray) -> None:
    depth = decode_depth(encoded, depth_scale=depth_scale)
    assert depth.dtype == np.float32
    np.testing.assert_allclose(depth, expected, rtol=1e-6)


def test_zero_means_missing() -> None:
    raw = np.full((20, 20), 700, dtype=np.uint16)
    raw[3, 4] = 0
    depth = decode_depth(_png(raw))
    assert np.isnan(depth[3, 4]) and np.isfinite(depth).sum() == 399


def test_range_kind_converts_with_intrinsics() -> None:
    range_m = np.full((480, 640), 1.0, dtype=np.float32)
    depth = decode_depth(_tiff(range_m), kind="range", intrinsics=KINECT)
    np.testing.assert_allclose(depth, range_to_depth(range_m, KINECT))
    assert depth[0, 0] < 0.9 < depth[240, 320]


@pytest.mark.parametrize(
    ("call", "error", "match"),
    [
        pytest.param(lambda: decode_depth(b"hello world"), ImageDecodeError, "unrecognised", id="garbage"),
        pytest.param(
            lambda: decode_depth(_png(np.ones((9, 9), np.uint16))[:40]),
            ImageDecodeError,
            "truncated",
            id="truncated-png",
        ),
        pytest.param(lambda: decode_depth(_tiff(DEPTH_M)[:60]), ImageDecodeError, "TIFF", id="truncated-tiff"),
        pytest.param(lambda: decode_depth(_npy(DEPTH_M)[:70]), ImageDecodeError, "npy", id="truncated-npy"),
        pytest.param(lambda: decode_depth(_npy(np.ones((4, 4, 3)))), FrameShapeError, "single-channel", id="3ch"),
        pytest.param(lambda: decode_depth(_npy(np.ones((4, 4), complex))), FrameDtypeError, "integer", id="complex"),
        pytest.param(
            lambda: decode_depth(_tiff(DEPTH_M), kind="range"),
            IntrinsicsError,
            "intrinsics",
            id="range-without-intrinsics",
        ),
        pytest.param(
            lambda: decode_depth(_tiff(DEPTH_M), depth_scale=0),
            FrameDtypeError,
            "depth_scale",
            id="bad-scale",
        ),
        pytest.param(lambda: decode_depth(b"\xff\xd8\xff\xe0junk"), ImageDecodeError, "PNG, TIFF", id="jpeg-depth"),
        pytest.param(lambda: decode_rgb(_tiff(DEPTH_M)), ImageDecodeError, "PNG or JPEG", id="tiff-rgb"),
        pytest.param(lambda: decode_rgb(_png(np.ones((9, 9, 3), np.uint16))), FrameDtypeError, "8-bit", id="rgb16"),
        pytest.param(lambda: decode_mask(b"\xff\xd8\xff\xe0"), ImageDecodeError, "PNG", id="jpeg-mask"),
    ],
)
def test_bad_input_raises_specific_errors(call, error: type[Exception], match: str) -> None:
    with pytest.raises(error, match=match):
        call()


def test_decode_rgb_channel_handling() -> None:
    bgr = np.zeros((10, 12, 3), np.uint8)
    bgr[..., 2] = 200  # red in OpenCV's BGR order
    assert decode_rgb(_png(bgr))[0, 0].tolist() == [200, 0, 0]
    grey = decode_rgb(_png(np.full((10, 12), 77, np.uint8)))
    assert grey.shape == (10, 12, 3) and (grey == 77).all()
    bgra = np.dstack([bgr, np.full((10, 12), 255, np.uint8)])
    assert decode_rgb(_png(bgra))[0, 0].tolist() == [200, 0, 0]
    ok, jpeg = cv2.imencode(".jpg", bgr)
    assert ok and decode_rgb(jpeg.tobytes()).shape == (10, 12, 3)


def test_decode_mask() -> None:
    mask = np.zeros((10, 12), np.uint8)
    mask[2:4, 3:6] = 255
    decoded = decode_mask(_png(mask))
    assert decoded.dtype == bool and decoded.sum() == 6
    assert decode_mask(_png(np.dstack([mask] * 3))).sum() == 6


def test_sniff_format() -> None:
    assert sniff_format(_png(np.zeros((2, 2), np.uint8))) == "png"
    assert sniff_format(_npy(np.zeros(2))) == "npy"
    assert sniff_format(_tiff(np.zeros((2, 2), np.float32))) == "tiff"
