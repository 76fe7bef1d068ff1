"""Hypothesis properties of every decoder and field parser a request reaches: whatever the bytes or text (random,
truncated or overwritten valid files, headers announcing extreme sizes), each returns a well-formed value or
raises the service's own input error (a 4xx), never anything else (a 500)."""

from __future__ import annotations

import io
import struct

import numpy as np
import pytest
import tifffile
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.api.fields import parse_intrinsics, parse_roi, parse_transform
from app.core.decode import DepthKind, decode_depth, decode_mask, decode_rgb, image_size
from app.core.gripper import parse_gripper
from app.core.rgbd import CameraIntrinsics
from app.errors import InvalidFrameError
from tests.fuzz_inputs import png_claiming, uploads

FUZZ = settings(max_examples=300, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])
CAMERA = CameraIntrinsics(fx=131.25, fy=131.25, cx=79.5, cy=59.5)
SIDE = st.integers(0, 2**32 - 1)


def _npy(header: str, body: bytes) -> bytes:
    text = header.encode("latin1", "replace")
    text += b" " * (-(len(text) + 11) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(text)) + text + body


NPY_HEADERS = st.builds(
    "{{'descr': {!r}, 'fortran_order': {}, 'shape': {}, }}".format,
    st.sampled_from(["<f4", "<f8", "<u2", "|u1", "|O", "<c8", "<U8", "V8", "<f2", "garbage"]),
    st.sampled_from(["False", "True", "1", "None"]),
    st.one_of(
        st.lists(st.integers(-5, 10**12), max_size=4).map(tuple),
        st.text(max_size=20),
    ),
)


def _refused_or(check) -> object:
    """Run ``check``; an input error is a pass (the service answers 4xx), anything else propagates."""
    try:
        return check()
    except InvalidFrameError:
        return None


@FUZZ
@given(data=uploads())
def test_rgb_decoding_returns_uint8_rgb_or_an_input_error(data: bytes) -> None:
    image = _refused_or(lambda: decode_rgb(data))
    if image is not None:
        assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3


@FUZZ
@given(data=uploads(), kind=st.sampled_from(list(DepthKind)), scale=st.just(0.001) | st.floats())
def test_depth_decoding_returns_float_metres_or_an_input_error(data: bytes, kind: DepthKind, scale: float) -> None:
    depth = _refused_or(lambda: decode_depth(data, depth_scale=scale, kind=kind, intrinsics=CAMERA))
    if depth is not None:
        assert depth.dtype == np.float32 and depth.ndim == 2
        valid = depth[np.isfinite(depth)]
        assert (valid > 0).all()


@FUZZ
@given(data=uploads())
def test_mask_decoding_returns_a_boolean_image_or_an_input_error(data: bytes) -> None:
    mask = _refused_or(lambda: decode_mask(data))
    if mask is not None:
        assert mask.dtype == np.bool_ and mask.ndim == 2


@FUZZ
@given(width=SIDE, height=SIDE, bit_depth=st.sampled_from([1, 8, 16, 3]), colour=st.sampled_from([0, 2, 3, 4, 6, 7]))
def test_png_headers_of_any_size_are_refused_or_decoded_small(
    width: int, height: int, bit_depth: int, colour: int
) -> None:
    data = png_claiming(width, height, bit_depth, colour)
    for decode in (decode_rgb, decode_depth, decode_mask):
        image = _refused_or(lambda decode=decode: decode(data))
        if image is not None:
            assert image.shape[0] * image.shape[1] <= 4096 * 4096


@FUZZ
@given(header=NPY_HEADERS, body=st.binary(max_size=64))
def test_npy_headers_are_parsed_strictly(header: str, body: bytes) -> None:
    depth = _refused_or(lambda: decode_depth(_npy(header, body)))
    if depth is not None:
        assert depth.nbytes <= 4 * 64


def test_a_tiff_of_many_pages_reads_only_its_first() -> None:
    buffer = io.BytesIO()
    tifffile.imwrite(buffer, np.ones((40, 60, 80), np.float32), compression="zlib")
    assert decode_depth(buffer.getvalue()).shape == (60, 80)
    assert image_size(buffer.getvalue()) == (80, 60)


NUMBER_TEXT = st.one_of(
    st.text(max_size=200),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=20).map(lambda xs: ",".join(map(str, xs))),
    st.recursive(st.floats() | st.integers() | st.booleans() | st.text(max_size=3), st.lists, max_leaves=30).map(
        lambda v: str(v).replace("'", '"')
    ),
)


@FUZZ
@given(text=NUMBER_TEXT)
def test_number_fields_parse_or_refuse(text: str) -> None:
    camera = _refused_or(lambda: parse_intrinsics(text))
    assert camera is None or (camera.fx > 0 and camera.fy > 0)
    region = _refused_or(lambda: parse_roi(text, (120, 160)))
    assert region is None or (0 <= region.x0 < region.x1 <= 160 and 0 <= region.y0 < region.y1 <= 120)
    transform = _refused_or(lambda: parse_transform(text))
    assert transform is None or (transform.shape == (4, 4) and np.isfinite(transform).all())
    _refused_or(lambda: parse_gripper(text))


@pytest.mark.parametrize("text", ['{"max_opening_m": 1e308, "plate_width_m": 0.02}', '{"max_opening_m": []}'])
def test_gripper_json_out_of_range_is_an_input_error(text: str) -> None:
    with pytest.raises(InvalidFrameError):
        parse_gripper(text)
