from __future__ import annotations

from contextlib import nullcontext

import numpy as np
import pytest

from app.core.rgbd import CameraIntrinsics, RGBDFrame, backproject, depth_to_range, range_to_depth
from app.errors import EmptyDepthError, FrameDtypeError, FrameShapeError, FrameSizeError, IntrinsicsError
from tests.factories import KINECT

RGB = np.zeros((48, 64, 3), dtype=np.uint8)
DEPTH = np.full((48, 64), 0.8, dtype=np.float32)


@pytest.mark.parametrize(
    ("kwargs", "outcome"),
    [
        pytest.param({}, nullcontext(), id="valid"),
        pytest.param({"depth_m": None}, nullcontext(), id="rgb-only"),
        pytest.param(
            {"depth_m": DEPTH[:, :60]},
            pytest.raises(FrameShapeError, match=r"depth shape \(48, 60\) != rgb"),
            id="depth-shape-mismatch",
        ),
        pytest.param({"rgb": RGB[..., 0]}, pytest.raises(FrameShapeError, match="H x W x 3"), id="rgb-2d"),
        pytest.param({"rgb": RGB.astype(np.float32)}, pytest.raises(FrameDtypeError, match="uint8"), id="rgb-float"),
        pytest.param(
            {"depth_m": DEPTH.astype(np.uint16)},
            pytest.raises(FrameDtypeError, match="floating"),
            id="depth-int",
        ),
        pytest.param({"depth_m": np.full_like(DEPTH, np.nan)}, pytest.raises(EmptyDepthError), id="all-missing"),
        pytest.param({"depth_m": np.zeros_like(DEPTH)}, pytest.raises(EmptyDepthError), id="all-zero"),
        pytest.param(
            {"rgb": np.zeros((8, 64, 3), np.uint8), "depth_m": None},
            pytest.raises(FrameSizeError),
            id="too-small",
        ),
        pytest.param(
            {"rgb": np.zeros((9000, 16, 3), np.uint8), "depth_m": None},
            pytest.raises(FrameSizeError),
            id="too-large",
        ),
        pytest.param(
            {"background_rgb": RGB[:40]},
            pytest.raises(FrameShapeError, match="background shape"),
            id="background-mismatch",
        ),
        pytest.param({"depth_m": DEPTH[None]}, pytest.raises(FrameShapeError, match="H x W"), id="depth-3d"),
    ],
)
def test_frame_validation(kwargs: dict, outcome) -> None:
    with outcome:
        RGBDFrame(**({"rgb": RGB, "depth_m": DEPTH, "intrinsics": KINECT} | kwargs))


def test_invalid_depth_values_become_nan() -> None:
    depth = DEPTH.copy()
    depth[0, 0], depth[0, 1], depth[0, 2] = -1.0, 0.0, np.inf
    frame = RGBDFrame(rgb=RGB, depth_m=depth)
    assert np.isnan(frame.depth_m[0, :3]).all()
    assert frame.valid_depth is not None and frame.valid_depth.sum() == depth.size - 3
    assert depth[0, 0] == -1.0, "the caller's array must not be modified"


@pytest.mark.parametrize(
    ("build", "outcome"),
    [
        pytest.param(lambda: CameraIntrinsics(525, 525, 319.5, 239.5), nullcontext(), id="valid"),
        pytest.param(lambda: CameraIntrinsics(0, 525, 319.5, 239.5), pytest.raises(IntrinsicsError), id="zero-f"),
        pytest.param(lambda: CameraIntrinsics(np.nan, 525, 1, 1), pytest.raises(IntrinsicsError), id="nan"),
        pytest.param(
            lambda: CameraIntrinsics.preset("realsense_x"),
            pytest.raises(IntrinsicsError, match="kinect_v1"),
            id="unknown-preset",
        ),
        pytest.param(
            lambda: CameraIntrinsics.from_matrix(np.eye(2)),
            pytest.raises(IntrinsicsError, match="3x3"),
            id="matrix-shape",
        ),
        pytest.param(
            lambda: CameraIntrinsics.from_matrix([[500, 3, 1], [0, 500, 1], [0, 0, 1]]),
            pytest.raises(IntrinsicsError, match="skew"),
            id="skew",
        ),
        pytest.param(
            lambda: CameraIntrinsics.from_matrix([[500, 0, 1], [0, 500, 1], [0, 1, 1]]),
            pytest.raises(IntrinsicsError, match="pinhole"),
            id="not-pinhole",
        ),
    ],
)
def test_intrinsics_validation(build, outcome) -> None:
    with outcome:
        build()


def test_intrinsics_from_matrix_round_trip() -> None:
    assert CameraIntrinsics.from_matrix(KINECT.matrix()) == KINECT
    assert CameraIntrinsics(525.0, 525.0, 319.5, 239.5) == KINECT


def test_backproject_plane_and_project_back() -> None:
    cloud = backproject(DEPTH, KINECT)
    assert cloud.shape == (48, 64, 3)
    np.testing.assert_allclose(cloud[..., 2], 0.8)
    # Pixel (x=10, y=20) → X = (10 - cx) z / fx, Y = (20 - cy) z / fy.
    np.testing.assert_allclose(cloud[20, 10], [(10 - 319.5) * 0.8 / 525, (20 - 239.5) * 0.8 / 525, 0.8], rtol=1e-6)
    np.testing.assert_allclose(KINECT.project(cloud[20, 10]), [10, 20], atol=1e-4)


def test_range_depth_conversions_are_inverse_and_keep_nan() -> None:
    rng = np.random.default_rng(3)
    range_m = rng.uniform(0.5, 2.0, size=(480, 640)).astype(np.float32)
    range_m[5, 5] = np.nan
    depth = range_to_depth(range_m, KINECT)
    assert np.isnan(depth[5, 5])
    assert (depth[np.isfinite(depth)] <= range_m[np.isfinite(range_m)]).all()
    np.testing.assert_allclose(depth[239, 319], range_m[239, 319], rtol=1e-5)  # near the optical axis z ≈ range
    np.testing.assert_allclose(depth_to_range(depth, KINECT), range_m, rtol=1e-6)
    # The range of a back-projected point is its norm.
    cloud = backproject(depth, KINECT)
    np.testing.assert_allclose(np.linalg.norm(cloud[100, 600]), range_m[100, 600], rtol=1e-5)


def test_point_cloud_needs_depth_and_intrinsics() -> None:
    with pytest.raises(IntrinsicsError):
        RGBDFrame(rgb=RGB, depth_m=DEPTH).point_cloud()
    with pytest.raises(EmptyDepthError):
        RGBDFrame(rgb=RGB, intrinsics=KINECT).point_cloud()
    assert RGBDFrame(rgb=RGB, depth_m=DEPTH, intrinsics=KINECT).point_cloud().shape == (48, 64, 3)
