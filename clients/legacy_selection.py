"""The demo client's own re-ranking of the service's top-k, from before the service ranked for execution itself:
``choose_by_centring(capture, result)`` (``python -m clients.robot_client --selection legacy``).

Kept only as the baseline the service's own ranking is measured against on the same seeds (issue #32: this
re-ranking lifted 86 of 90 fresh seeds where the service's top-1 then lifted 69); the robot side's own choice is
now :mod:`clients.grasp_selection`, which keeps what only a robot knows.

Every input is what a real robot has at the moment it asks: the frame it sent (depth in metres, the intrinsics), its
own ``camera_to_base``, its gripper's widest opening and finger size, and the service's answer; nothing is read from
a simulator. The table is found in the frame itself (the most common height in the base frame), the object as what
stands above it (:class:`clients.grasp_selection.TableView`). For each of the top-k rectangles, in the table plane
(base frame, metres):

* the **strip** is the object's points within :data:`STRIP_HALF_M` of the rectangle's centre line (the closing
  axis through its centre) — the part of the object the pads would close on; with fewer than
  :data:`MIN_STRIP_POINTS` of them between the open fingers the rectangle is beside the object (it grasps air);
* the grasp is **recentred** along its closing axis on the strip's middle, and kept only when the strip's width
  leaves :data:`CLEARANCE_M` between each side and a fully open finger;
* the kept grasps are ranked by the distance of their recentred centre to the object's centroid, plus
  :data:`WIDTH_WEIGHT` times the strip's width, with the service's probability breaking near-ties
  (:data:`PROBABILITY_WEIGHT_M` metres per unit of probability). These weights were chosen by hand on the tuning
  seeds 1000–1099 (``reports/sim/tuning/README.md``).

When no rectangle passes, the service's best is used as it came (``fallback``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from clients.grasp_selection import (
    MAX_OPENING_M,
    MIN_STRIP_POINTS,
    ChosenGrasp,
    TableView,
    closing_axis_base,
    service_best,
    strip_of,
)

#: Free table (metres) wanted between each side of the strip and a fully open pad.
CLEARANCE_M = 0.006
#: The band (metres below the object's highest point) whose points give its centre.
TOP_BAND_M = 0.015
#: How many metres of distance to the centroid one unit of the service's probability is worth.
PROBABILITY_WEIGHT_M = 0.02
#: Metres of distance to the centroid that one metre of strip width costs: 1 cm wider weighs as 5 mm further out.
#: Chosen on the tuning seeds 1000–1099 only (their loaves of bread; the runs are in reports/sim/tuning/README.md):
#: a larger weight starts to prefer thin strips across an object's corner.
WIDTH_WEIGHT = 0.5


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


def top_centroid(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """The mean of the object's points within :data:`TOP_BAND_M` of its highest (the 99th percentile): seen
    obliquely, a tall object's side facing the camera holds as many points as its top, all on one edge of its
    footprint, and would pull a plain mean off the middle."""
    top = np.percentile(points[:, 2], 99)
    return points[points[:, 2] > top - TOP_BAND_M].mean(axis=0)


def choose_by_centring(capture: Any, result: Any) -> ChosenGrasp:
    """The grasp the robot executes, from the service's ``result.grasps`` and the robot's own ``capture`` (rgb,
    depth_m, intrinsics, camera_to_base); the service's best pose when no rectangle passes (see the module)."""
    _, depth_m, intrinsics, camera_to_base = capture
    view = TableView.from_capture(depth_m, intrinsics, camera_to_base)
    points = view.object_points()
    fallback = service_best(result, "fallback: " + ("no object above the table" if len(points) == 0 else "none fits"))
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
