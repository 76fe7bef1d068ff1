"""The robot's own choice among the service's top-k rectangles, from its own depth frame: ``choose(capture, result)``.

Why this is legitimate: every input is what a real robot has at the moment it asks — the frame it sent (depth in
metres, the intrinsics), its own ``camera_to_base``, its gripper's widest opening and finger size, and the
service's answer. Nothing is read from a simulator: no object pose, size, kind or segmentation. The table is found
in the frame itself (the most common height in the base frame), the object as what stands above it.

Why it is needed: the service ranks rectangles by how much they look like a grasp in Cornell's images; its top
probabilities on one object differ by a percent or two, and its top-1 often sits on a corner or a tip, or spans a
side wider than the gripper opens. The robot knows what the service cannot: where its fingers go. For each of the
top-k rectangles, in the table plane (base frame, metres):

* the **strip** is the object's points within :data:`STRIP_HALF_M` of the rectangle's centre line (the closing
  axis through its centre) — the part of the object the pads would close on; with fewer than
  :data:`MIN_STRIP_POINTS` of them between the open fingers the rectangle is beside the object (it grasps air);
* the grasp is **recentred** along its closing axis on the strip's middle (a parallel gripper closing off-centre
  pushes the object before it holds it), and kept only when the strip's width leaves :data:`CLEARANCE_M` between
  each side and a fully open finger — i.e. the fingers can descend beside the object onto free table;
* the kept grasps are ranked by the distance of their recentred centre to the object's centroid (a grasp through
  the middle neither slips off a tip nor tips the object on lifting), plus :data:`WIDTH_WEIGHT` times the strip's
  width (of two grasps through the middle, the narrower closes across the object's short axis, where a rounded
  loaf is squeezed out of the pads less often: see :data:`WIDTH_WEIGHT`), with the service's probability breaking
  near-ties (:data:`PROBABILITY_WEIGHT_M` metres per unit of probability).

When no rectangle passes, the service's best is used as it came (``fallback``). The chosen grasp becomes a
base-frame pose here (the service gives a pose for its best rectangle only): its centre, its closing axis in the
table plane, and the strip's top.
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
#: Free table (metres) wanted between each side of the strip and a fully open pad.
CLEARANCE_M = 0.006
#: A point this far (metres) above the table is the object's.
OBJECT_HEIGHT_M = 0.006
#: The band (metres below the object's highest point) whose points give its centre.
TOP_BAND_M = 0.015
#: Fewer object points than this in the strip: the rectangle is beside the object.
MIN_STRIP_POINTS = 15
#: How many metres of distance to the centroid one unit of the service's probability is worth.
PROBABILITY_WEIGHT_M = 0.02
#: Metres of distance to the centroid that one metre of strip width costs: 1 cm wider weighs as 5 mm further out.
#: Chosen on the tuning seeds 1000–1099 only (their loaves of bread; the runs are in reports/sim/tuning/README.md):
#: a larger weight starts to prefer thin strips across an object's corner.
WIDTH_WEIGHT = 0.5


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


def assess(view: TableView, grasp: Any, points: NDArray[np.float64], centroid: NDArray[np.float64]):
    """One rectangle in the table plane: ``(chosen grasp or None, why not)``."""
    centre = view.point_at(grasp.x, grasp.y)
    axis = closing_axis_base(view, grasp)
    if centre is None or axis is None:
        return None, "no depth at the rectangle"
    along, strip, between = strip_of(points, centre, axis)
    if np.count_nonzero(between) < MIN_STRIP_POINTS:
        return None, "beside the object"
    low, high = np.percentile(along[strip], [1, 99])
    width = float(high - low)
    if width > MAX_OPENING_M - 2 * CLEARANCE_M:
        return None, f"the object is {width * 100:.1f} cm across the closing axis"
    middle = centre[:2] + axis[:2] * (low + high) / 2
    top = float(np.percentile(points[strip, 2], 95))
    distance = float(np.linalg.norm(middle - centroid[:2]))
    chosen = ChosenGrasp(
        position_m=np.array([middle[0], middle[1], top]),
        closing_axis=axis,
        opening_m=width,
        index=None,
        probability=float(grasp.probability),
        reason="robot",
        centroid_distance_m=distance,
    )
    return chosen, ""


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


def top_centroid(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """The mean of the object's points within :data:`TOP_BAND_M` of its highest (the 99th percentile): seen
    obliquely, a tall object's side facing the camera holds as many points as its top, all on one edge of its
    footprint, and would pull a plain mean off the middle."""
    top = np.percentile(points[:, 2], 99)
    return points[points[:, 2] > top - TOP_BAND_M].mean(axis=0)


def choose(capture: Any, result: Any) -> ChosenGrasp:
    """The grasp the robot executes, from the service's ``result.grasps`` and the robot's own ``capture`` (rgb,
    depth_m, intrinsics, camera_to_base); the service's best pose when no rectangle passes (see the module)."""
    _, depth_m, intrinsics, camera_to_base = capture
    view = TableView.from_capture(depth_m, intrinsics, camera_to_base)
    points = view.object_points()
    fallback = _service_best(result, "fallback: " + ("no object above the table" if len(points) == 0 else "none fits"))
    if len(points) == 0:
        return fallback
    centroid = top_centroid(points)
    best: tuple[float, ChosenGrasp] | None = None
    for index, grasp in enumerate(result.grasps):
        chosen, _ = assess(view, grasp, points, centroid)
        if chosen is None:
            continue
        score = chosen.centroid_distance_m - PROBABILITY_WEIGHT_M * chosen.probability + WIDTH_WEIGHT * chosen.opening_m
        if best is None or score < best[0]:
            best = (score, _with_index(chosen, index))
    return fallback if best is None else best[1]


def _with_index(chosen: ChosenGrasp, index: int) -> ChosenGrasp:
    return ChosenGrasp(**{**chosen.__dict__, "index": index, "reason": f"robot: rectangle {index} of the top-k"})


def _service_best(result: Any, reason: str) -> ChosenGrasp:
    pose = result.pose_base
    return ChosenGrasp(
        position_m=np.asarray(pose.position_m, dtype=np.float64),
        closing_axis=np.asarray(pose.closing_axis, dtype=np.float64),
        opening_m=float(pose.opening_m),
        index=None,
        probability=float(result.best.probability),
        reason=reason,
    )
