"""Finite but absurd numbers in ``POST /grasp`` (issue #31, defect 1): each is a 4xx with a specific code, never a
500 from arithmetic that overflows further in. The reproducer was ``intrinsics=1e-40,1e-40,320,240`` (infinities
reached the forest); the rest of its class are the other numbers that reach arithmetic: the focal lengths and the
principal point, depth values and ``depth_scale``, the camera-to-base translation and the gripper's sizes."""

from __future__ import annotations

import io
import json
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path

import cv2
import numpy as np
import pytest
import tifffile
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.config import Settings
from app.core.gripper import Gripper
from app.core.pose import check_transform
from app.core.rgbd import CameraIntrinsics, RGBDFrame, clean_depth
from app.datasets.synthetic import SyntheticScene
from app.errors import EmptyDepthError, GripperError, IntrinsicsError, InvalidFrameError
from app.main import create_app

KINECT = "525,525,319.5,239.5"
IDENTITY_WITH = "1,0,0,{x},0,1,0,0,0,0,1,0,0,0,0,1"


@pytest.fixture(scope="module")
def client(served_store: Path) -> TestClient:
    with TestClient(create_app(Settings(model_store_dir=served_store)), raise_server_exceptions=False) as test_client:
        yield test_client


def _png(rgb: np.ndarray) -> bytes:
    return cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))[1].tobytes()


def _tiff(depth_m: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    tifffile.imwrite(buffer, depth_m.astype(np.float32))
    return buffer.getvalue()


def _post(client: TestClient, scene: SyntheticScene, depth_m: np.ndarray | None = None, **fields: str):
    depth = scene.sample.frame.depth_m if depth_m is None else depth_m
    files = {
        "rgb": ("rgb.png", _png(scene.sample.frame.rgb), "image/png"),
        "depth": ("depth.tiff", _tiff(depth), "image/tiff"),
    }
    return client.post("/grasp", files=files, data=fields)


@pytest.mark.parametrize(
    ("fields", "status", "code"),
    [
        pytest.param({"intrinsics": "1e-40,1e-40,320,240"}, 422, "invalid_intrinsics", id="the-reproducer"),
        pytest.param({"intrinsics": "1e-40,1e-40,320,240", "gripper": "rethink_electric"}, 422,
                     "invalid_intrinsics", id="reproducer-with-a-gripper"),
        pytest.param({"intrinsics": "1e30,1e30,320,240"}, 422, "invalid_intrinsics", id="huge-focal"),
        pytest.param({"intrinsics": "525,525,1e30,240"}, 422, "invalid_intrinsics", id="principal-point-far-off"),
        pytest.param({"intrinsics": "525,525,5000,240"}, 422, "invalid_intrinsics", id="principal-point-past-frame"),
        pytest.param({"intrinsics": "2,2,320,240"}, 422, "invalid_intrinsics", id="fisheye-field-of-view"),
        pytest.param({"intrinsics": "900000,900000,320,240"}, 422, "invalid_intrinsics", id="pinhole-field-of-view"),
        pytest.param({"intrinsics": "1e-40,1e-40,320,240", "depth_kind": "range"}, 422, "invalid_intrinsics",
                     id="range-conversion"),
        pytest.param({"intrinsics": KINECT, "camera_to_base": IDENTITY_WITH.format(x="1e300")}, 422, "invalid_field",
                     id="transform-1e300-m"),
        pytest.param({"intrinsics": KINECT, "camera_to_base": IDENTITY_WITH.format(x="1500")}, 422, "invalid_field",
                     id="transform-in-millimetres"),
        pytest.param({"intrinsics": KINECT, "gripper": '{"max_opening_m": 1e-9, "plate_width_m": 0.01}'}, 422,
                     "invalid_gripper", id="gripper-opening-1e-9"),
        pytest.param({"intrinsics": KINECT, "gripper": '{"max_opening_m": 0.08, "plate_width_m": 0.01, '
                      '"finger_depth_m": 1e-300}'}, 422, "invalid_gripper", id="gripper-fingers-1e-300"),
        pytest.param({"intrinsics": KINECT, "camera_to_base": IDENTITY_WITH.format(x="0.5")}, 200, None,
                     id="a-plausible-request"),
        pytest.param({"intrinsics": "15,15,320,240", "gripper": "rethink_electric"}, None, None,
                     id="widest-view-with-a-gripper"),
        pytest.param({"intrinsics": "360000,360000,320,240", "gripper": "rethink_electric"}, 422, "invalid_intrinsics",
                     id="narrowest-view-with-a-gripper"),
    ],
)  # fmt: skip
def test_absurd_numbers_are_a_4xx(
    client: TestClient, served_scene: SyntheticScene, fields: dict, status: int | None, code: str | None
) -> None:
    response = _post(client, served_scene, **fields)
    if status is None:  # within every bound: the answer may be "no object" but never an internal error
        assert response.status_code in (200, 422), response.text
        assert response.json().get("code") != "internal_error"
        return
    assert response.status_code == status, response.text
    if code is not None:
        assert response.json()["code"] == code


@pytest.mark.parametrize(
    ("depth", "fields", "code"),
    [
        pytest.param(3e38, {"intrinsics": KINECT}, "empty_depth", id="3e38-m"),
        pytest.param(1e-30, {"intrinsics": KINECT, "gripper": "rethink_electric"}, "empty_depth", id="1e-30-m"),
        pytest.param(1000.0, {"intrinsics": KINECT}, "empty_depth", id="millimetres-as-metres"),
    ],
)
def test_absurd_depth_values_are_missing_and_a_frame_of_them_is_refused(
    client: TestClient, served_scene: SyntheticScene, depth: float, fields: dict, code: str
) -> None:
    frame_depth = np.where(np.isfinite(served_scene.sample.frame.depth_m), depth, np.nan)
    response = _post(client, served_scene, frame_depth, **fields)
    assert (response.status_code, response.json()["code"]) == (422, code), response.text
    assert "[0.001, 100] m" in response.json()["detail"]


def test_an_object_of_absurd_depth_on_a_plausible_table_is_no_500(
    client: TestClient, served_scene: SyntheticScene
) -> None:
    depth = np.where(served_scene.sample.mask, 1e-20, served_scene.sample.frame.depth_m)  # it crashed the search
    response = _post(client, served_scene, depth, intrinsics=KINECT, gripper="rethink_electric")
    assert response.status_code in (200, 422) and response.json().get("code") != "internal_error", response.text


def test_a_tiny_depth_scale_is_refused_as_empty_depth(client: TestClient, served_scene: SyntheticScene) -> None:
    millimetres = np.nan_to_num(served_scene.sample.frame.depth_m * 1000).astype(np.uint16)
    files = {
        "rgb": ("rgb.png", _png(served_scene.sample.frame.rgb), "image/png"),
        "depth": ("depth.png", cv2.imencode(".png", millimetres)[1].tobytes(), "image/png"),
    }
    response = client.post(
        "/grasp", files=files, data={"intrinsics": KINECT, "depth_scale": "1e-30", "gripper": "rethink_electric"}
    )
    assert (response.status_code, response.json()["code"]) == (422, "empty_depth"), response.text


_MAGNITUDES = st.sampled_from([1e-300, 1e-40, 1e-9, 1e-3, 0.5, 1.0, 15.0, 525.0, 1e4, 1e6, 1e9, 1e38, 1e300])
_SIGNED = st.builds(lambda m, s: m * s, _MAGNITUDES, st.sampled_from([1.0, -1.0]))


@settings(max_examples=30, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    fx=_MAGNITUDES,
    fy=_MAGNITUDES,
    cx=_SIGNED,
    depth_scale=st.sampled_from([1e-300, 1e-30, 1e-6, 1e-3, 1.0]),
    translation=_SIGNED,
    opening=_MAGNITUDES,
    fingers=_MAGNITUDES,
)
def test_no_finite_number_reaches_an_internal_error(
    client: TestClient,
    served_scene: SyntheticScene,
    fx: float,
    fy: float,
    cx: float,
    depth_scale: float,
    translation: float,
    opening: float,
    fingers: float,
) -> None:
    millimetres = np.nan_to_num(served_scene.sample.frame.depth_m * 1000).astype(np.uint16)
    files = {
        "rgb": ("rgb.png", _png(served_scene.sample.frame.rgb), "image/png"),
        "depth": ("depth.png", cv2.imencode(".png", millimetres)[1].tobytes(), "image/png"),
    }
    gripper = {"max_opening_m": opening, "plate_width_m": 0.01, "finger_depth_m": fingers}
    fields = {
        "intrinsics": f"{fx!r},{fy!r},{cx!r},240",
        "depth_scale": repr(depth_scale),
        "camera_to_base": IDENTITY_WITH.format(x=repr(translation)),
        "gripper": json.dumps(gripper),
    }
    response = client.post("/grasp", files=files, data=fields)
    assert response.status_code < 500, response.text


@pytest.mark.parametrize(
    ("values", "outcome"),
    [
        pytest.param((525.0, 525.0, 319.5, 239.5), nullcontext(), id="kinect"),
        pytest.param((1.0, 1e6, 0.0, 0.0), nullcontext(), id="the-bounds"),
        pytest.param((0.999, 525.0, 319.5, 239.5), pytest.raises(IntrinsicsError, match="focal"), id="under-1-px"),
        pytest.param((525.0, 1.1e6, 319.5, 239.5), pytest.raises(IntrinsicsError, match="focal"), id="over-1e6-px"),
        pytest.param((525.0, 525.0, 3e4, 239.5), pytest.raises(IntrinsicsError, match="principal"), id="far-off"),
    ],
)
def test_intrinsics_bounds(values: tuple[float, ...], outcome: AbstractContextManager) -> None:
    with outcome:
        CameraIntrinsics(*values)


@pytest.mark.parametrize(
    ("values", "outcome"),
    [
        pytest.param((525.0, 525.0, 319.5, 239.5), nullcontext(), id="kinect"),
        pytest.param((525.0, 525.0, 900.0, 239.5), nullcontext(), id="a-crop-of-a-larger-frame"),
        pytest.param((525.0, 525.0, 1300.0, 239.5), pytest.raises(IntrinsicsError, match="principal"), id="2w+"),
        pytest.param((525.0, 525.0, 319.5, -481.0), pytest.raises(IntrinsicsError, match="principal"), id="-h-"),
        pytest.param((13.0, 525.0, 319.5, 239.5), pytest.raises(IntrinsicsError, match="field of view"), id="175+"),
        pytest.param((525.0, 4e5, 319.5, 239.5), pytest.raises(IntrinsicsError, match="field of view"), id="0.1-"),
    ],
)
def test_intrinsics_against_the_frame(values: tuple[float, ...], outcome: AbstractContextManager) -> None:
    with outcome:
        CameraIntrinsics(*values).check_frame(480, 640)


def test_depth_outside_the_measurable_range_is_missing() -> None:
    depth = np.array([[0.0, 5e-4, 1e-3, 0.7], [100.0, 100.5, 3e38, np.nan]], np.float32)
    cleaned = clean_depth(depth)
    assert np.isfinite(cleaned).tolist() == [[False, False, True, True], [True, False, False, False]]
    with pytest.raises(EmptyDepthError, match=r"\[0.001, 100\] m"):
        RGBDFrame(rgb=np.zeros((16, 16, 3), np.uint8), depth_m=np.full((16, 16), 700.0, np.float32))


@pytest.mark.parametrize(
    ("translation", "outcome"),
    [
        pytest.param(99.0, nullcontext(), id="99-m"),
        pytest.param(101.0, pytest.raises(InvalidFrameError, match="at most 100 m"), id="101-m"),
        pytest.param(1e300, pytest.raises(InvalidFrameError, match="at most 100 m"), id="1e300-m"),
    ],
)
def test_the_transform_translation_is_bounded(translation: float, outcome: AbstractContextManager) -> None:
    transform = np.eye(4)
    transform[0, 3] = translation
    with outcome:
        check_transform(transform)


@pytest.mark.parametrize(
    ("sizes", "outcome"),
    [
        pytest.param({"max_opening_m": 0.001, "plate_width_m": 0.001, "finger_depth_m": 0.001}, nullcontext(),
                     id="the-lower-bounds"),
        pytest.param({"max_opening_m": 0.0009, "plate_width_m": 0.01}, pytest.raises(GripperError, match="max_opening"),
                     id="opening-under-1-mm"),
        pytest.param({"max_opening_m": 0.08, "plate_width_m": 0.01, "finger_depth_m": 1e-300},
                     pytest.raises(GripperError, match="finger_depth"), id="fingers-1e-300"),
    ],
)  # fmt: skip
def test_gripper_sizes_are_bounded_below(sizes: dict, outcome: AbstractContextManager) -> None:
    with outcome:
        Gripper(**sizes)
