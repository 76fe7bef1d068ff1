"""The robot's side of choosing a grasp: what only a robot knows, on top of the service's own ranking.

``choose(capture, result)`` walks the service's grasps in its order (it re-centres them on the object, checks them
against the gripper in metres and vetoes what the gripper cannot execute: ``app/core/grasp_checks.py``) and takes
the first the robot can reach: its grasp centre in the robot's base frame within :data:`REACH_BASE_M` (a box of the
table both of Baxter's arms reach top-down; nearer the body the wrist runs into the torso). The best grasp's pose is
the service's own (``pose_base``); another's is built here from the robot's own depth frame
(:func:`as_drawn` of its re-centred rectangle). When none is reachable the service's best is used as it came.

Also here, because the trial collection (:mod:`clients.baxter_sim.collect`) executes rectangles as the service
would: :class:`TableView` (the frame as the robot sees its table, base frame) and :func:`as_drawn`.

The demo client's earlier re-ranking of the top-k by its own centring rule is :mod:`clients.legacy_selection`,
kept as the baseline the service's ranking is compared with.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

#: Baxter's electric gripper (robosuite's model): widest opening between the pads, metres.
MAX_OPENING_M = 0.079
#: Half the width (metres, along the jaw) of the object strip the pads close on: a pad is ~2 cm wide.
STRIP_HALF_M = 0.012
#: A point this far (metres) above the table is the object's.
OBJECT_HEIGHT_M = 0.006
#: Fewer object points than this in the strip: the rectangle is beside the object.
MIN_STRIP_POINTS = 15


@dataclass(frozen=True, eq=False)
class ChosenGrasp:
    """A base-frame grasp the robot will execute: ``position_m`` (the strip's top above the recentred centre),
    ``closing_axis`` (unit, horizontal), ``opening_m`` (the strip's width), with where it came from: ``index`` into
    the service's ``grasps`` (``None`` for the service's own best pose), ``reason`` in words."""

    position_m: NDArray[np.float64]
    closing_axis: NDArray[np.float64]
    opening_m: float
    index: int | None
    probability: float
    reason: str
    centroid_distance_m: float | None = None


@dataclass(frozen=True, eq=False)
class TableView:
    """The frame as the robot sees its table: ``xyz`` (H, W, 3) base-frame points (NaN where no depth),
    ``table_z`` the table's height (base z, metres), ``object_mask`` (H, W) the largest blob standing on it."""

    xyz: NDArray[np.float64]
    table_z: float
    object_mask: NDArray[np.bool_]

    @classmethod
    def from_capture(cls, depth_m: NDArray[np.floating], intrinsics: Any, camera_to_base: NDArray) -> TableView:
        depth = np.asarray(depth_m, dtype=np.float64)
        fx, fy, cx, cy = (float(v) for v in intrinsics)
        rows, cols = np.indices(depth.shape)
        valid = np.isfinite(depth) & (depth > 0)
        z = np.where(valid, depth, np.nan)
        camera = np.stack([(cols - cx) / fx * z, (rows - cy) / fy * z, z], axis=-1)
        transform = np.asarray(camera_to_base, dtype=np.float64)
        xyz = camera @ transform[:3, :3].T + transform[:3, 3]
        heights = xyz[..., 2][valid]
        if heights.size == 0:
            raise ValueError("the depth frame has no valid pixel")
        # The table is the frame's dominant plane: the most common base-frame height, in 2 mm bins.
        counts, edges = np.histogram(heights, bins=np.arange(heights.min(), heights.max() + 0.004, 0.002))
        table_z = float(np.median(heights[np.abs(heights - edges[np.argmax(counts)] - 0.001) < 0.003]))
        above = valid & (xyz[..., 2] > table_z + OBJECT_HEIGHT_M)
        count, labels, stats, _ = cv2.connectedComponentsWithStats(above.astype(np.uint8), connectivity=8)
        if count <= 1:
            return cls(xyz, table_z, np.zeros_like(above))
        largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        return cls(xyz, table_z, labels == largest)

    def object_points(self) -> NDArray[np.float64]:
        """(N, 3) base-frame points of the object."""
        return self.xyz[self.object_mask]

    def point_at(self, x_px: float, y_px: float, radius_px: int = 2) -> NDArray[np.float64] | None:
        """The median base-frame point of the valid pixels within ``radius_px`` of (x, y) pixels, or ``None``."""
        h, w = self.object_mask.shape
        c, r = round(x_px), round(y_px)
        patch = self.xyz[
            max(0, r - radius_px) : min(h, r + radius_px + 1), max(0, c - radius_px) : min(w, c + radius_px + 1)
        ]
        patch = patch.reshape(-1, 3)
        patch = patch[np.isfinite(patch).all(axis=1)]
        return None if patch.size == 0 else np.median(patch, axis=0)


def closing_axis_base(view: TableView, grasp: Any) -> NDArray[np.float64] | None:
    """The rectangle's closing axis (pixels (cos θ, sin θ): the edge from corner 0 to 1) as a unit vector in the
    table plane (base frame): the two ends of the opening deprojected at the centre's camera depth."""
    half = 0.5 * max(float(grasp.opening_px), 4.0)
    direction = np.array([np.cos(grasp.angle_rad), np.sin(grasp.angle_rad)])
    ends = [view.point_at(grasp.x + s * half * direction[0], grasp.y + s * half * direction[1]) for s in (-1, 1)]
    if ends[0] is None or ends[1] is None:
        return None
    axis = (ends[1] - ends[0])[:2]
    norm = float(np.linalg.norm(axis))
    return None if norm < 1e-6 else np.array([axis[0] / norm, axis[1] / norm, 0.0])


def strip_of(
    points: NDArray[np.float64], centre: NDArray[np.float64], axis: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_]]:
    """The object's ``points`` (N, 3) against a rectangle's ``centre`` and unit closing ``axis`` (base frame):
    each point's offset ``along`` the axis (metres), whether it lies in the ``strip`` (within :data:`STRIP_HALF_M`
    of the axis), and whether it lies in the strip ``between`` the fully open fingers."""
    offset = points[:, :2] - centre[:2]
    along = offset @ axis[:2]
    strip = np.abs(offset @ np.array([-axis[1], axis[0]])) < STRIP_HALF_M
    return along, strip, strip & (np.abs(along) < MAX_OPENING_M / 2)


def as_drawn(view: TableView, grasp: Any) -> ChosenGrasp | None:
    """The rectangle executed as the service drew it, for labelling it by its outcome
    (:mod:`clients.baxter_sim.collect`): centred where it is, closing along its axis, the gripper fully open, at
    the height of the object's points under its strip (those of :func:`assess`), or of the table seen at its
    centre when the strip holds none. ``None`` without depth at the rectangle."""
    centre = view.point_at(grasp.x, grasp.y)
    axis = closing_axis_base(view, grasp)
    if centre is None or axis is None:
        return None
    points = view.object_points()
    top = float(centre[2])
    if len(points):
        _, _, between = strip_of(points, centre, axis)
        if np.count_nonzero(between) >= MIN_STRIP_POINTS:
            top = max(top, float(np.percentile(points[between, 2], 95)))
    return ChosenGrasp(
        position_m=np.array([centre[0], centre[1], top]),
        closing_axis=axis,
        opening_m=MAX_OPENING_M,
        index=None,
        probability=float(grasp.probability),
        reason="as drawn",
    )


#: Where the robot reaches a top-down grasp, base frame, metres: (x min, x max), (y min, y max), (z min, z max).
#: The simulated Baxter's objects stand at base x 0.60–0.76, y −0.10–0.10 (``clients/baxter_sim/scene.py``); nearer
#: than base x 0.55 the top-down wrist runs into its body, and both arms reach ±0.35 m across.
REACH_BASE_M = ((0.55, 0.95), (-0.35, 0.35), (-0.3, 0.4))


def reachable(position_base: NDArray[np.float64]) -> bool:
    """Whether a grasp centre (base frame, metres) lies in :data:`REACH_BASE_M`."""
    return all(low <= float(v) <= high for v, (low, high) in zip(position_base, REACH_BASE_M, strict=True))


def choose(capture: Any, result: Any) -> ChosenGrasp:
    """The grasp the robot executes: the first of the service's ``result.grasps``, in its order, that is not vetoed
    and whose centre the robot can reach (see the module docstring), from the robot's ``capture`` (rgb, depth_m,
    intrinsics, camera_to_base)."""
    _, depth_m, intrinsics, camera_to_base = capture
    view = None
    for index, grasp in enumerate(result.grasps):
        checks = getattr(grasp, "checks", None) or {}
        if checks.get("vetoed"):
            continue
        if index == 0 and result.pose_base is not None:
            pose = service_best(result, "robot: the service's best, reachable", index=0)
        else:
            view = view or TableView.from_capture(depth_m, intrinsics, camera_to_base)
            drawn = as_drawn(view, grasp.executed if hasattr(grasp, "executed") else grasp)
            if drawn is None:
                continue
            pose = ChosenGrasp(**{**drawn.__dict__, "index": index, "reason": f"robot: the service's rank {index}"})
        if reachable(pose.position_m):
            return pose
    return service_best(result, "fallback: no grasp the robot can reach")


def service_best(result: Any, reason: str, index: int | None = None) -> ChosenGrasp:
    """The service's best grasp as it came: its base-frame pose (``result.pose_base``) and probability."""
    pose = result.pose_base
    return ChosenGrasp(
        position_m=np.asarray(pose.position_m, dtype=np.float64),
        closing_axis=np.asarray(pose.closing_axis, dtype=np.float64),
        opening_m=float(pose.opening_m),
        index=index,
        probability=float(result.best.probability),
        reason=reason,
    )
