from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.pose import check_transform, grasp_pose
from app.core.rectangles import GraspRectangle
from app.core.rgbd import RGBDFrame
from app.errors import InvalidFrameError, PoseUnavailable
from tests.factories import KINECT


def _plane_frame(depth_m: float = 0.8, tilt_rad: float = 0.0) -> RGBDFrame:
    """A plane at ``depth_m`` in front of the Kinect, tilted about the camera x axis by ``tilt_rad``."""
    rays = KINECT.ray_directions(480, 640)
    normal = np.array([0.0, math.sin(tilt_rad), -math.cos(tilt_rad)])
    t = depth_m * normal[2] / (rays @ normal)  # points p = t r with n·p = n·(0, 0, depth)
    depth = (rays[..., 2] * t).astype(np.float32)
    return RGBDFrame(rgb=np.zeros((480, 640, 3), np.uint8), depth_m=depth, intrinsics=KINECT)


@pytest.mark.parametrize("angle_deg", [0.0, 30.0, -60.0, 89.0])
def test_pose_on_a_frontal_plane(angle_deg: float) -> None:
    rect = GraspRectangle(x=400.0, y=300.0, angle=math.radians(angle_deg), opening_px=70.0, jaw_px=35.0)
    pose, base = grasp_pose(_plane_frame(0.8), rect)
    assert base is None and pose.frame_id == "camera_optical"
    np.testing.assert_allclose(pose.position_m, [(400 - 319.5) / 525 * 0.8, (300 - 239.5) / 525 * 0.8, 0.8], atol=1e-5)
    np.testing.assert_allclose(pose.approach, [0, 0, 1], atol=1e-9)
    a = math.radians(angle_deg)
    np.testing.assert_allclose(pose.closing_axis, [math.cos(a), math.sin(a), 0], atol=1e-9)
    rotation = pose.rotation()
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    assert pose.opening_m == pytest.approx(70 * 0.8 / 525, rel=1e-5)
    assert pose.jaw_m == pytest.approx(35 * 0.8 / 525, rel=1e-5)
    roll, pitch, yaw = pose.roll_pitch_yaw_rad
    from scipy.spatial.transform import Rotation

    np.testing.assert_allclose(Rotation.from_euler("xyz", [roll, pitch, yaw]).as_matrix(), rotation, atol=1e-9)


def test_normal_approach_follows_a_tilted_surface() -> None:
    tilt = math.radians(25)
    rect = GraspRectangle(x=320.0, y=240.0, angle=0.0, opening_px=60.0, jaw_px=30.0)
    pose, _ = grasp_pose(_plane_frame(0.8, tilt), rect, approach="normal")
    # The surface normal (towards the camera) is (0, sin t, -cos t)... the gripper approaches against it.
    np.testing.assert_allclose(pose.approach, [0.0, -math.sin(tilt), math.cos(tilt)], atol=2e-3)
    assert abs(np.dot(pose.approach, pose.closing_axis)) < 1e-9


def test_base_frame_pose_applies_the_transform() -> None:
    rect = GraspRectangle(x=320.0, y=240.0, angle=0.4, opening_px=60.0, jaw_px=30.0)
    transform = np.eye(4)
    transform[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # a quarter turn about z
    transform[:3, 3] = [0.5, 0.0, 1.2]
    camera, base = grasp_pose(_plane_frame(0.8), rect, camera_to_base=transform)
    expected = transform[:3, :3] @ np.array(camera.position_m) + transform[:3, 3]
    np.testing.assert_allclose(base.position_m, expected, atol=1e-9)
    np.testing.assert_allclose(base.rotation(), transform[:3, :3] @ camera.rotation(), atol=1e-9)
    assert base.frame_id == "base" and base.opening_m == camera.opening_m


@pytest.mark.parametrize(
    ("matrix", "message"),
    [
        (np.eye(3), "4x4"),
        (np.diag([2.0, 1.0, 1.0, 1.0]), "rigid"),
        (np.diag([-1.0, 1.0, 1.0, 1.0]), "reflection"),
    ],
)
def test_bad_transforms(matrix: np.ndarray, message: str) -> None:
    with pytest.raises(InvalidFrameError, match=message):
        check_transform(matrix)


def test_pose_needs_depth_and_intrinsics() -> None:
    rect = GraspRectangle(x=320.0, y=240.0, angle=0.0, opening_px=60.0, jaw_px=30.0)
    rgb = np.zeros((480, 640, 3), np.uint8)
    with pytest.raises(PoseUnavailable, match="no depth"):
        grasp_pose(RGBDFrame(rgb=rgb), rect)
    with pytest.raises(PoseUnavailable, match="intrinsics"):
        grasp_pose(RGBDFrame(rgb=rgb, depth_m=np.ones((480, 640), np.float32)), rect)
    depth = np.ones((480, 640), np.float32)
    depth[200:280, 280:360] = np.nan
    with pytest.raises(PoseUnavailable, match="middle strip"):
        grasp_pose(RGBDFrame(rgb=rgb, depth_m=depth, intrinsics=KINECT), rect)
