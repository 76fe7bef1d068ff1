"""Regression tests for the reproducers of issue #13 handled so far: strict number fields, the angle step's lower
bound, log level names in any case, and one JSON error shape for the framework's errors and unexpected ones."""

from __future__ import annotations

from contextlib import AbstractContextManager, nullcontext
from pathlib import Path

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from pydantic import ValidationError

from app.api.fields import MAX_NUMBER_TEXT, parse_intrinsics, parse_roi, parse_transform
from app.config import Settings
from app.errors import RequestFieldError
from app.main import create_app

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
