"""Regression tests for the reproducers of issue #13 handled so far: strict number fields, the angle step's lower
bound, log level names in any case, and one JSON error shape for the framework's errors and unexpected ones."""

from __future__ import annotations

import io
from collections import OrderedDict
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path

import cv2
import numpy as np
import pytest
import tifffile
from fastapi import FastAPI
from fastapi.testclient import TestClient
from pydantic import ValidationError

from app.api.fields import MAX_NUMBER_TEXT, parse_intrinsics, parse_roi, parse_transform
from app.config import Settings
from app.core import rgbd
from app.core.decode import decode_depth, decode_rgb, image_size
from app.core.rgbd import CameraIntrinsics
from app.errors import FrameDtypeError, FrameShapeError, FrameSizeError, ImageDecodeError, RequestFieldError
from app.main import create_app
from app.store import ModelStore
from tests.factories import make_grasp_model
from tests.fuzz_inputs import png_claiming

IDENTITY = "1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1"


@pytest.mark.parametrize(
    "text",
    [
        pytest.param("[[525,0,319.5],[0,525]]", id="ragged"),
        pytest.param('["a","b","c","d"]', id="strings"),
        pytest.param("[{},{},{},{}]", id="objects"),
        pytest.param("[" + "9" * 400 + ",1,1,1]", id="400-digit-integer"),
        pytest.param("[" * 100_000, id="deep-nesting"),
        pytest.param("[" * 1500 + "]" * 1500, id="nesting-within-the-length-limit"),
        pytest.param("525_0,525,319.5,239.5", id="underscore"),
        pytest.param("٥٢٥,525,319.5,239.5", id="non-ascii-digits"),
        pytest.param("[true,true,true,true]", id="booleans"),
        pytest.param("nan,1,1,1", id="nan"),
        pytest.param("[Infinity,1,1,1]", id="infinity"),
        pytest.param("[[1,2],[3,4]]", id="matrix-of-the-wrong-size"),
        pytest.param("1," * MAX_NUMBER_TEXT, id="too-long"),
    ],
)
@pytest.mark.parametrize("field", ["intrinsics", "roi", "camera_to_base"])
def test_malformed_number_fields_are_refused(field: str, text: str) -> None:
    parse = {
        "intrinsics": parse_intrinsics,
        "roi": lambda t: parse_roi(t, (480, 640)),
        "camera_to_base": parse_transform,
    }[field]
    with pytest.raises(RequestFieldError):
        parse(text)


@pytest.mark.parametrize(
    ("text", "outcome"),
    [
        pytest.param("525,525,319.5,239.5", nullcontext(525.0), id="csv"),
        pytest.param("525 525 319.5 239.5", nullcontext(525.0), id="spaces"),
        pytest.param("[[525,0,319.5],[0,525,239.5],[0,0,1]]", nullcontext(525.0), id="K"),
        pytest.param('{"fx": 525, "fy": 525, "cx": 319.5, "cy": 239.5}', nullcontext(525.0), id="object"),
        pytest.param('{"fx": "525", "fy": 525, "cx": 319.5, "cy": 239.5}', pytest.raises(RequestFieldError), id="str"),
        pytest.param("5.25e2,525,319.5,239.5", nullcontext(525.0), id="exponent"),
    ],
)
def test_valid_intrinsics_still_read(text: str, outcome: AbstractContextManager[float]) -> None:
    with outcome as fx:
        assert parse_intrinsics(text).fx == fx  # type: ignore[union-attr]


def test_a_transform_as_a_4x4_matrix_or_16_numbers() -> None:
    assert parse_transform(IDENTITY) is not None
    assert parse_transform("[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]") is not None


@pytest.mark.parametrize(("value", "level"), [("warning", "WARNING"), ("Info", "INFO"), (" debug ", "DEBUG")])
def test_log_levels_in_any_case(monkeypatch: pytest.MonkeyPatch, value: str, level: str) -> None:
    monkeypatch.setenv("GRASP_LOG_LEVEL", value)
    assert Settings().log_level == level


def test_an_unknown_log_level_is_refused_at_configuration(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GRASP_LOG_LEVEL", "loud")
    with pytest.raises(ValidationError, match="unknown log level"):
        Settings()


@pytest.fixture
def client(tmp_path: Path) -> TestClient:
    app: FastAPI = create_app(Settings(model_store_dir=tmp_path))

    @app.get("/crash")
    def crash() -> None:
        raise RuntimeError("a bug")

    return TestClient(app)


def test_an_unexpected_exception_is_a_json_500_and_the_next_request_works(client: TestClient) -> None:
    response = client.get("/crash")
    assert response.status_code == 500
    assert response.json() == {"detail": "internal error", "code": "internal_error"}
    assert client.get("/health").status_code == 200


@pytest.mark.parametrize(
    ("method", "path", "status", "code"),
    [("get", "/nowhere", 404, "not_found"), ("delete", "/health", 405, "method_not_allowed")],
)
def test_framework_errors_carry_a_code(client: TestClient, method: str, path: str, status: int, code: str) -> None:
    response = client.request(method, path)
    assert (response.status_code, response.json()["code"]) == (status, code)


def test_a_multipart_body_with_too_many_fields_is_a_400_with_a_code(client: TestClient) -> None:
    fields = {f"f{k}": "x" for k in range(1100)}  # Starlette's parser stops at 1000
    response = client.post("/grasp", data=fields, files={"rgb": ("r.png", b"x", "image/png")})
    assert response.status_code == 400 and response.json()["code"] == "bad_request"


@pytest.mark.parametrize(("step", "status"), [("0.001", 422), ("0.5", 422), ("1", 503)])
def test_the_angle_step_has_a_lower_bound(client: TestClient, step: str, status: int) -> None:
    """Refused before anything runs (this store has no model: a valid request gets 503, not the search)."""
    response = client.post("/grasp", data={"angle_step_deg": step}, files={"rgb": ("r.png", b"x", "image/png")})
    assert response.status_code == status, response.text


def _npy_header(header: str) -> bytes:
    text = header + " " * (118 - len(header)) + "\n"
    return b"\x93NUMPY\x01\x00" + len(text).to_bytes(2, "little") + text.encode()


@pytest.mark.parametrize(
    ("data", "error"),
    [
        pytest.param(
            _npy_header("{'descr': '<f4', 'fortran_order': False, 'shape': (100000000000,), }"),
            FrameShapeError,
            id="a-header-claiming-100-billion-values",
        ),
        pytest.param(
            _npy_header("{'descr': '<f4', 'fortran_order': False, 'shape': (4, 4), "), ImageDecodeError, id="unclosed"
        ),
        pytest.param(_npy_header("{'descr': '|O', 'fortran_order': False, 'shape': (4, 4), }"), FrameDtypeError,
                     id="object-dtype"),
        pytest.param(_npy_header("{'descr': '<f4', 'fortran_order': False, 'shape': (40, 40), }") + b"\0" * 100,
                     ImageDecodeError, id="fewer-bytes-than-promised"),
    ],
)  # fmt: skip
def test_crafted_npy_depth_is_refused_before_any_allocation(data: bytes, error: type[Exception]) -> None:
    with pytest.raises(error):
        decode_depth(data)


def test_a_valid_npy_depth_reads() -> None:
    buffer = io.BytesIO()
    np.save(buffer, np.full((48, 64), 1500, np.uint16))
    assert decode_depth(buffer.getvalue()).shape == (48, 64)


def test_the_ray_length_cache_is_bounded_in_bytes(monkeypatch: pytest.MonkeyPatch) -> None:
    """Client-chosen intrinsics and sizes cannot grow the cache past its byte budget."""
    monkeypatch.setattr(rgbd, "RAY_CACHE_BYTES", 4 * 640 * 480 * 8)
    monkeypatch.setattr(rgbd, "_ray_cache", OrderedDict())
    for k in range(12):
        camera = CameraIntrinsics(fx=500.0 + k, fy=500.0, cx=320.0, cy=240.0)
        rgbd.range_to_depth(np.ones((480, 640), np.float32), camera)
    assert sum(a.nbytes for a in rgbd._ray_cache.values()) <= rgbd.RAY_CACHE_BYTES
    assert len(rgbd._ray_cache) == 4
    rgbd.range_to_depth(np.ones((8192, 1024), np.float32), CameraIntrinsics(fx=500.0, fy=500.0, cx=1, cy=1))
    assert len(rgbd._ray_cache) == 4, "an array over a quarter of the budget is not kept"


def _tiff(shape: tuple[int, int]) -> bytes:
    buffer = io.BytesIO()
    tifffile.imwrite(buffer, np.zeros(shape, np.uint8), compression="zlib")
    return buffer.getvalue()


@pytest.mark.parametrize(
    ("data", "decode"),
    [
        pytest.param(png_claiming(30000, 30000), decode_rgb, id="png-rgb-30000-square"),
        pytest.param(png_claiming(30000, 30000), decode_depth, id="png-depth-30000-square"),
        pytest.param(png_claiming(8193, 10), decode_rgb, id="png-side-over-8192"),
        pytest.param(_tiff((5000, 5000)), decode_depth, id="tiff-25-megapixels"),
    ],
)
def test_oversized_images_are_refused_from_their_header(data: bytes, decode) -> None:
    with pytest.raises(FrameSizeError, match="by its header"):
        decode(data)


def test_image_size_reads_headers_only() -> None:
    rgb = np.zeros((48, 64, 3), np.uint8)
    jpeg = cv2.imencode(".jpg", rgb)[1].tobytes()
    assert image_size(cv2.imencode(".png", rgb)[1].tobytes()) == (64, 48)
    assert image_size(jpeg) == (64, 48)
    assert image_size(_tiff((48, 64))) == (64, 48)
    assert decode_rgb(jpeg, max_pixels=64 * 48).shape == (48, 64, 3)
    with pytest.raises(FrameSizeError):
        decode_rgb(jpeg, max_pixels=64 * 48 - 1)


def test_the_service_refuses_a_huge_png_with_a_422(tmp_path: Path) -> None:
    ModelStore(tmp_path).publish("grasp-forest", make_grasp_model(1), {})
    with TestClient(create_app(Settings(model_store_dir=tmp_path))) as client:
        response = client.post("/grasp", files={"rgb": ("r.png", png_claiming(30000, 30000), "image/png")})
    assert response.status_code == 422 and response.json()["code"] == "frame_size"
