"""The fingers' volumes in 3-D against every object point near a grasp, wherever the camera sees it.

:mod:`app.core.grasp_checks` measures a candidate on the pixels of its pad band: the image strip along the
rectangle. Seen from above that strip holds everything the fingers pass. Seen obliquely (a robot's head camera is
tilted by tens of degrees) it does not: a tall box's top lies above and behind its side in 3-D but elsewhere in the
image, so a rectangle drawn on the box's side has a band of free-looking pixels while a top-down finger comes down
onto the box's top. This check builds each finger's volume in metres and looks for object points inside it among
all the object pixels near the object, whatever pixels they project to.

Frames and units are those of :mod:`app.core.grasp_checks`: the **support plane** (``up`` its unit normal
towards the camera, ``origin_height`` = ``up`` · a point of it), heights in metres above it, and **lateral**
coordinates in metres in the plane (an orthonormal basis ``e1``, ``e2`` perpendicular to ``up``). For a candidate
whose grasp point (camera optical frame, metres) lies at lateral ``c``, with closing axis ``a`` and ``b`` across it:

* the **pads** close on the object points with ``|s| ≤ width / 2`` and ``|t| ≤ max(plate / 2, TOP_HALF_ACROSS_M)``
  (``s``, ``t`` the lateral offsets along ``a`` and ``b``); their 95th percentile height is the **top**, and the
  fingertips come ``grasp_depth_m`` below it, never lower than ``tip_clearance_m`` above the support;
* each **finger**, the gripper fully open, is the box ``max_opening / 2 ≤ ±s ≤ max_opening / 2 + thickness``,
  ``|t| ≤ plate / 2``, from the fingertips up: an object point more than ``obstacle_height_m`` above the fingertips
  whose ``|t| ≤ plate / 2`` is an **obstacle**;
* the **clearance** is the signed distance along the axis from the fingers' boxes to the nearest obstacle: negative
  when one lies inside a finger's box (by how far), positive the margin to the nearest otherwise (an obstacle
  between the fingers is the object they close on); ``inf`` with no obstacle at all.

Only the pixels of an object (the foreground's) are obstacles: the table under the fingers is what the fingertips'
height keeps them above, and a curved or noisy table would otherwise read as an obstacle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

#: Points of the objects near the object the cloud keeps at most (a regular subsample of the pixels): the
#: clearance is a minimum over points, so a finer grid finds an obstacle's edge more exactly at more cost.
MAX_POINTS = 2500
#: Half the width (metres, across the closing axis) of the strip whose highest points set the top, at least:
#: a gripper's plate is often narrower than what it sits on (the Rethink pads are 8 mm).
TOP_HALF_ACROSS_M = 0.01


@dataclass(frozen=True, eq=False)
class ObjectCloud:
    """The object points near one object: ``lateral`` (P, 2) metres in the support plane's basis ``basis``
    (2, 3), ``height`` (P,) metres above the plane (only points above it)."""

    lateral: NDArray[np.float64]
    height: NDArray[np.float64]
    basis: NDArray[np.float64]

    @classmethod
    def around(cls, frame_points: NDArray[np.float64], up: NDArray[np.float64], origin_height: float) -> ObjectCloud:
        """The cloud of ``frame_points`` (P, 3; camera optical frame, metres, NaN rows dropped) above the support
        plane ``(up, origin_height)``."""
        points = frame_points[np.isfinite(frame_points).all(axis=1)]
        basis = lateral_basis(up)
        height = points @ up - origin_height
        keep = height > 0
        return cls(points[keep] @ basis.T, height[keep], basis)


def lateral_basis(up: NDArray[np.float64]) -> NDArray[np.float64]:
    """(2, 3) an orthonormal basis of the plane perpendicular to unit ``up``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = helper - (helper @ up) * up
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(up, e1)])


@dataclass(frozen=True)
class FingerGeometry:
    """What the volume check needs of the gripper and the checks' constants, metres (see the module docstring)."""

    max_opening_m: float
    plate_width_m: float
    thickness_m: float
    grasp_depth_m: float
    tip_clearance_m: float
    obstacle_height_m: float


@dataclass(frozen=True, eq=False)
class NearPairs:
    """The (candidate, point) pairs of a cloud within a reach of each candidate's grasp centre, laterally: ``rows``
    the candidate and ``index`` the point of each pair (grouped by candidate, in order), ``s`` and ``t`` the point's
    offsets (metres) along and across (signed) the candidate's closing axis, ``height`` its height."""

    rows: NDArray[np.intp]
    index: NDArray[np.intp]
    s: NDArray[np.float64]
    t: NDArray[np.float64]
    height: NDArray[np.float64]

    @classmethod
    def of(
        cls, cloud: ObjectCloud, grasp_points: NDArray[np.float64], axes: NDArray[np.float64], reach_m: float
    ) -> NearPairs:
        """The pairs within ``reach_m`` of grasp points ``grasp_points`` (m, 3) with closing axes ``axes`` (m, 3,
        perpendicular to ``up``), camera optical frame. Only those pairs matter to a check of the fingers or the
        plates: a few in a hundred of the window's points, so the rest is computed on them alone."""
        centre = grasp_points @ cloud.basis.T  # (m, 2)
        axis = axes @ cloud.basis.T
        axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
        across = np.stack([-axis[:, 1], axis[:, 0]], axis=1)
        lateral = cloud.lateral
        rows, index = np.nonzero(
            ((lateral[None, :, 0] - centre[:, None, 0]) ** 2 + (lateral[None, :, 1] - centre[:, None, 1]) ** 2)
            <= reach_m**2
        )
        offset = lateral[index] - centre[rows]
        s = np.einsum("pk,pk->p", offset, axis[rows])
        t = np.einsum("pk,pk->p", offset, across[rows])
        return cls(rows, index, s, t, cloud.height[index])


def finger_volume_clearance(
    cloud: ObjectCloud,
    grasp_points: NDArray[np.float64],
    axes: NDArray[np.float64],
    widths_m: NDArray[np.float64],
    fingers: FingerGeometry,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(m,) each candidate's clearance (metres; ``inf`` without an obstacle) and (m,) its top's height (metres
    above the support; NaN where no object point lies between the pads), for grasp points ``grasp_points`` (m, 3)
    and closing axes ``axes`` (m, 3, perpendicular to ``up``), both camera optical frame, and the object's widths
    ``widths_m`` (m,) between the pads (see the module docstring)."""
    m = grasp_points.shape[0]
    if cloud.height.size == 0 or m == 0:
        return np.full(m, np.inf), np.full(m, np.nan)
    half, top_half = fingers.max_opening_m / 2, max(fingers.plate_width_m / 2, TOP_HALF_ACROSS_M)
    pairs = NearPairs.of(cloud, grasp_points, axes, math.hypot(half + fingers.thickness_m, top_half))
    rows, s, t, height = pairs.rows, pairs.s, np.abs(pairs.t), pairs.height
    between = (np.abs(s) <= widths_m[rows] / 2) & (t <= top_half)
    top = grouped_percentile(height[between], rows[between], m, 95.0)
    tip = fingertip_heights(top, fingers.grasp_depth_m, fingers.tip_clearance_m)
    above = np.nan_to_num(tip, nan=np.inf)[rows] + fingers.obstacle_height_m
    obstacle = (t <= fingers.plate_width_m / 2) & (height > above)
    beyond = np.abs(s[obstacle]) - half  # < 0 between the fingers, 0..thickness inside one
    clearance = np.full(m, np.inf)
    np.minimum.at(clearance, rows[obstacle], np.maximum(-beyond, beyond - fingers.thickness_m))
    return clearance, top


def fingertip_heights(top_m: NDArray[np.float64], grasp_depth_m: float, tip_clearance_m: float) -> NDArray[np.float64]:
    """The fingertips' heights (metres above the support) for objects' tops ``top_m``: ``grasp_depth_m`` below the
    top, never lower than ``tip_clearance_m`` (NaN where the top is)."""
    return np.maximum(top_m - grasp_depth_m, tip_clearance_m)


def grouped_percentile(values: NDArray[np.float64], groups: NDArray[np.intp], m: int, q: float) -> NDArray[np.float64]:
    """(m,) the ``q``th percentile (linear, as NumPy's default) of the ``values`` of each group 0..m−1 (``groups``
    the group of each value), NaN for a group without values."""
    if values.size == 0:
        return np.full(m, np.nan)
    order = np.lexsort((values, groups))
    ordered = values[order]
    count = np.bincount(groups, minlength=m)
    start = np.cumsum(count) - count
    position = np.maximum(count - 1, 0) * q / 100.0
    low = np.floor(position).astype(np.intp)
    high = np.minimum(low + 1, np.maximum(count - 1, 0))
    weight = position - low
    last = ordered.size - 1
    value = ordered[np.minimum(start + low, last)] * (1 - weight) + ordered[np.minimum(start + high, last)] * weight
    return np.where(count > 0, value, np.nan)
