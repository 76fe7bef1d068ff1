"""The gripper's hand above its fingers in 3-D against every object point near a grasp: the approach path's
collision check beyond the fingers.

A top-down grasp brings down more than the fingers. Above them comes the hand: the palm and the fingers' roots,
usually wider than the fingers' span along the closing axis and wider than a plate across it. On a cluttered
table a neighbour taller than the object grasped stands where the hand comes down: the descent stops on it
(the fingertips never reach the grasp height) or knocks it over, while the fingers' volumes
(:mod:`app.core.finger_volume`) are clear. On the simulated Baxter that is robosuite's gripper base, a cylinder
10 cm long along the closing axis whose lowest point is 5.4 cm above the fingertips.

Frames and units are those of :mod:`app.core.finger_volume`: lateral metres in the support plane (``s`` along the
closing axis from the grasp's centre, ``t`` across it), heights above the plane. The **hand** is the box
``|s| ≤ hand_length / 2``, ``|t| ≤ hand_width / 2``, from ``hand_above_tips`` above the fingertips up: the gripper's
own sizes (:class:`app.core.gripper.Gripper`). ``hand_clearance_m`` is the height of its lowest point above the
highest object point inside its footprint: negative when a point lies inside the hand's volume on the way down (by
how far), ``inf`` when no object point lies under it. Every object's points count, the grasped one's too: what the
camera sees of them; what another object hides, it cannot (:mod:`app.core.unseen_volume`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.core.finger_volume import NearPairs, ObjectCloud


@dataclass(frozen=True)
class HandGeometry:
    """The hand's sizes, metres: along the closing axis, across it, and its lowest point above the fingertips."""

    length_m: float
    width_m: float
    above_tips_m: float


def hand_clearance(
    cloud: ObjectCloud,
    grasp_points: NDArray[np.float64],
    axes: NDArray[np.float64],
    tips_m: NDArray[np.float64],
    hand: HandGeometry,
) -> NDArray[np.float64]:
    """(m,) each candidate's hand clearance (metres; ``inf`` with no object point under the hand, NaN where its
    fingertips' height ``tips_m`` (m,) is), for grasp points ``grasp_points`` (m, 3) and closing axes ``axes`` (m, 3,
    perpendicular to the support's normal), camera optical frame (see the module docstring)."""
    m = grasp_points.shape[0]
    clearance = np.full(m, np.inf)
    if cloud.height.size and m:
        half_length, half_width = hand.length_m / 2, hand.width_m / 2
        pairs = NearPairs.of(cloud, grasp_points, axes, math.hypot(half_length, half_width))
        under = (np.abs(pairs.s) <= half_length) & (np.abs(pairs.t) <= half_width)
        bottom = np.nan_to_num(tips_m, nan=np.inf) + hand.above_tips_m
        np.minimum.at(clearance, pairs.rows[under], bottom[pairs.rows[under]] - pairs.height[under])
    return np.where(np.isnan(tips_m), np.nan, clearance)
