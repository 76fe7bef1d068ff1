"""How far inside the object's edge the gripper's plates close, across the closing axis.

A parallel gripper's plate is ``plate_width_m`` wide across its closing axis. Closed on a grasp whose centre line
runs near the object's edge, part of each plate hangs beside the object. The pads then squeeze a sliver (a box's
rim, a corner), and the object can pivot out of the grip as the arm rises. Such grasps are common where the
middle is out of reach: a box almost as wide as the opening has every grasp across its middle vetoed, and its
rims are what is left. The robot's tries of single objects show them lifted far less often than grasps with the
plates well inside the object (``reports/studies/edge_margin_probe/``). Objects that touch may share one mask
(the foreground's), and the margin is then the shared mask's: on cluttered tables it says less.

Frames and units are those of :mod:`app.core.finger_volume`: lateral metres in the support plane (``s`` along the
closing axis from the grasp's centre, ``t`` across it), heights above the plane. For each candidate, among the
object's **own** points (its mask's, not its neighbours') between the pads (``|s| ≤ width / 2``) and within
:data:`EDGE_REACH_M` across:

* the **top** is the 95th percentile height of those within ``max(plate / 2, TOP_HALF_ACROSS_M)`` of the centre
  line, and the fingertips ``grasp_depth_m`` below it (never lower than ``tip_clearance_m``), as the fingers' volume
  check places them;
* the object's extent across the axis is that of the points at or above the fingertips (what the pads close on);
* ``edge_margin_m`` = min(t_max, −t_min) − plate / 2: positive when both sides of both plates lie on the object
  (by how much the nearer side is inside its edge), negative when a plate hangs over the edge (by how far);
* ``across_offset_fraction`` = |t_max + t_min| / (t_max − t_min): how far the centre line is from the middle of
  that extent, over half of it (:func:`across_offset_fractions`).

:func:`across_extents` gives t_max and t_min, :func:`edge_margins` and :func:`across_offset_fractions` the two
checks of them.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from app.core.finger_volume import TOP_HALF_ACROSS_M, NearPairs, ObjectCloud, fingertip_heights, grouped_percentile

#: How far across the closing axis (metres, each side of the centre line) the object's extent is looked for:
#: beyond it the margin reads as this far, enough to tell a plate well inside from one near an edge.
EDGE_REACH_M = 0.05


def across_extents(
    cloud: ObjectCloud,
    grasp_points: NDArray[np.float64],
    axes: NDArray[np.float64],
    widths_m: NDArray[np.float64],
    plate_width_m: float,
    grasp_depth_m: float,
    tip_clearance_m: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(m,) and (m,): how far the object reaches each way across each candidate's closing axis (``t`` of its own
    points between the pads at or above the fingertips: the largest and the smallest, within :data:`EDGE_REACH_M`;
    NaN where none), for grasp points ``grasp_points`` (m, 3) and closing axes ``axes`` (m, 3, perpendicular to
    the support's normal), camera optical frame, the object's widths ``widths_m`` (m,) between the pads, over
    ``cloud``, the object's own points (see the module docstring)."""
    m = grasp_points.shape[0]
    high = np.full(m, -np.inf)
    low = np.full(m, np.inf)
    if cloud.height.size and m:
        half = np.nan_to_num(widths_m, nan=0.0) / 2
        pairs = NearPairs.of(cloud, grasp_points, axes, math.hypot(float(half.max()), EDGE_REACH_M))
        rows, s, t, height = pairs.rows, pairs.s, pairs.t, pairs.height
        between = (np.abs(s) <= half[rows]) & (np.abs(t) <= EDGE_REACH_M)
        centre_line = between & (np.abs(t) <= max(plate_width_m / 2, TOP_HALF_ACROSS_M))
        top = grouped_percentile(height[centre_line], rows[centre_line], m, 95.0)
        tip = fingertip_heights(top, grasp_depth_m, tip_clearance_m)
        closed_on = between & (height >= np.nan_to_num(tip, nan=np.inf)[rows])
        np.maximum.at(high, rows[closed_on], t[closed_on])
        np.minimum.at(low, rows[closed_on], t[closed_on])
    found = np.isfinite(high)
    return np.where(found, high, np.nan), np.where(found, low, np.nan)


def edge_margins(high: NDArray[np.float64], low: NDArray[np.float64], plate_width_m: float) -> NDArray[np.float64]:
    """(m,) each candidate's ``edge_margin_m`` from :func:`across_extents`' ``high`` and ``low``: how far inside the
    object's nearer edge the plates' side lies (negative: over it; NaN where there is no extent)."""
    return np.minimum(high, -low) - plate_width_m / 2


def across_offset_fractions(high: NDArray[np.float64], low: NDArray[np.float64]) -> NDArray[np.float64]:
    """(m,) how far each grasp's centre line lies from the middle of the object's extent across its closing axis
    (:func:`across_extents`' ``high`` and ``low``), over half that extent: 0 through the middle, 1 at an end, above
    1 when the whole extent lies to one side of the line (NaN where there is no extent). The extent is read within
    :data:`EDGE_REACH_M`, so on an object longer than twice that the fraction is a lower bound."""
    return np.abs(high + low) / np.maximum(high - low, 1e-9)
