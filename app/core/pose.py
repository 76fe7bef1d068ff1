"""The 7-D gripper configuration of a grasp rectangle: position, orientation, opening (the thesis's output).

Frames: the **camera optical frame** (REP-103: x right, y down, z forward, metres), and optionally a robot base
frame given by a 4×4 camera-to-base transform ``T`` (``p_base = T · p_camera``).

* **position** — the middle strip's median camera z (what the jaws close on, robust to the background showing
  between the jaws), back-projected at the rectangle's centre pixel;
* **approach** — the unit direction the gripper moves in to grasp: the optical axis (0, 0, 1) by default, or
  (``approach="normal"``) against the surface normal averaged over the middle strip;
* **closing axis** — the rectangle's closing direction (cos a, sin a) in the image, lifted to 3-D as (cos a, sin a,
  0) and made perpendicular to the approach;
* **orientation** — the gripper frame's axes as columns in the target frame: z = approach, y = closing axis,
  x = y × z; given as a quaternion (x, y, z, w) and as roll / pitch / yaw (radians; R = Rz(yaw)·Ry(pitch)·Rx(roll),
  extrinsic x-y-z), via ``scipy.spatial.transform.Rotation``;
* **opening / jaw length** in metres at the grasp depth (:func:`app.core.features.geometry.rectangle_size_m`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from app.core.features.geometry import middle_depth_m, rectangle_size_m
from app.core.features.strips import sample_points_xy
from app.core.features.surface import surface_maps
from app.core.rectangles import GraspRectangle
from app.core.rgbd import RGBDFrame
from app.errors import EmptyDepthError, IntrinsicsError, InvalidFrameError, PoseUnavailable

Approach = Literal["optical_axis", "normal"]
#: The farthest a robot's base may be from its camera along each axis, metres: a larger translation is a unit
#: mistake, and one of 1e300 m overflowed the pose to infinities.
MAX_TRANSLATION_M = 100.0


@dataclass(frozen=True)
class GraspPose:
    """A gripper pose in ``frame_id``; lengths in metres, angles in radians."""

    frame_id: str
    position_m: tuple[float, float, float]
    quaternion_xyzw: tuple[float, float, float, float]
    roll_pitch_yaw_rad: tuple[float, float, float]
    approach: tuple[float, float, float]
    closing_axis: tuple[float, float, float]
    opening_m: float
    jaw_m: float

    def rotation(self) -> NDArray[np.float64]:
        """The 3×3 rotation whose columns are the gripper's x, y (closing) and z (approach) axes."""
        return Rotation.from_quat(self.quaternion_xyzw).as_matrix()


def check_transform(camera_to_base: ArrayLike) -> NDArray[np.float64]:
    """A validated rigid 4×4 transform (raises :class:`InvalidFrameError` otherwise)."""
    t = np.asarray(camera_to_base, dtype=np.float64)
    if t.shape != (4, 4) or not np.isfinite(t).all():
        raise InvalidFrameError(f"camera_to_base must be a finite 4x4 matrix, got shape {t.shape}")
    rotation = t[:3, :3]
    if not np.allclose(t[3], [0, 0, 0, 1]) or not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-4):
        raise InvalidFrameError("camera_to_base must be rigid: orthonormal rotation and last row 0 0 0 1")
    if np.linalg.det(rotation) < 0:
        raise InvalidFrameError("camera_to_base must be a proper rotation (determinant +1), not a reflection")
    farthest = float(np.abs(t[:3, 3]).max())  # (not the norm, whose squares overflow for 1e300)
    if farthest > MAX_TRANSLATION_M:
        raise InvalidFrameError(
            f"camera_to_base translates by {farthest:.3g} m along an axis; at most {MAX_TRANSLATION_M:g} m "
            "(a transform in millimetres?)"
        )
    return t


def _pose(frame_id: str, position, rotation, opening_m: float, jaw_m: float) -> GraspPose:
    r = Rotation.from_matrix(rotation)
    roll, pitch, yaw = r.as_euler("xyz")
    return GraspPose(
        frame_id=frame_id,
        position_m=tuple(float(v) for v in position),  # type: ignore[arg-type]
        quaternion_xyzw=tuple(float(v) for v in r.as_quat()),  # type: ignore[arg-type]
        roll_pitch_yaw_rad=(float(roll), float(pitch), float(yaw)),
        approach=tuple(float(v) for v in rotation[:, 2]),  # type: ignore[arg-type]
        closing_axis=tuple(float(v) for v in rotation[:, 1]),  # type: ignore[arg-type]
        opening_m=opening_m,
        jaw_m=jaw_m,
    )


def _mean_normal(frame: RGBDFrame, rect: GraspRectangle) -> NDArray[np.float64] | None:
    points, strip = sample_points_xy(rect.as_array()[None, :])
    mid = points[0, strip == 1]
    h, w = frame.shape
    x0, y0 = int(max(mid[:, 0].min() - 4, 0)), int(max(mid[:, 1].min() - 4, 0))
    x1, y1 = int(min(mid[:, 0].max() + 5, w)), int(min(mid[:, 1].max() + 5, h))
    normals = surface_maps(frame.point_cloud_window(x0, y0, x1, y1)).normals
    cols = np.clip(np.rint(mid[:, 0]).astype(int) - x0, 0, x1 - x0 - 1)
    rows = np.clip(np.rint(mid[:, 1]).astype(int) - y0, 0, y1 - y0 - 1)
    picked = normals[rows, cols]
    picked = picked[np.isfinite(picked).all(axis=1)]
    if len(picked) == 0:
        return None
    mean = picked.mean(axis=0)
    return mean / np.linalg.norm(mean)


def grasp_pose(
    frame: RGBDFrame,
    rect: GraspRectangle,
    *,
    approach: Approach = "optical_axis",
    camera_to_base: ArrayLike | None = None,
) -> tuple[GraspPose, GraspPose | None]:
    """The pose in the camera optical frame, and in the base frame when ``camera_to_base`` is given.

    Raises :class:`PoseUnavailable` without depth or intrinsics, or when the middle strip has no valid depth.
    """
    if frame.depth_m is None:
        raise PoseUnavailable("no depth: a pose needs the grasp's distance")
    if frame.intrinsics is None:
        raise PoseUnavailable("no camera intrinsics: a pose needs them to back-project the grasp")
    transform = None if camera_to_base is None else check_transform(camera_to_base)
    params = rect.as_array()[None, :]
    z = float(middle_depth_m(params, frame.depth_m)[0])
    if not np.isfinite(z):
        raise PoseUnavailable("the grasp's middle strip has no valid depth")
    k = frame.intrinsics
    position = np.array([(rect.x - k.cx) / k.fx * z, (rect.y - k.cy) / k.fy * z, z])
    approach_axis = np.array([0.0, 0.0, 1.0])
    if approach == "normal":
        try:
            normal = _mean_normal(frame, rect)
        except (EmptyDepthError, IntrinsicsError):
            normal = None
        if normal is not None:
            approach_axis = -normal  # normals face the camera; the gripper moves against them
    closing = np.array([np.cos(rect.angle), np.sin(rect.angle), 0.0])
    closing -= closing.dot(approach_axis) * approach_axis
    closing /= np.linalg.norm(closing)
    x_axis = np.cross(closing, approach_axis)
    rotation = np.column_stack([x_axis, closing, approach_axis])
    opening_m, jaw_m = (float(v) for v in rectangle_size_m(params, frame.depth_m, k)[0])
    camera_pose = _pose("camera_optical", position, rotation, opening_m, jaw_m)
    if transform is None:
        return camera_pose, None
    base_position = transform[:3, :3] @ position + transform[:3, 3]
    base_pose = _pose("base", base_position, transform[:3, :3] @ rotation, opening_m, jaw_m)
    return camera_pose, base_pose
