"""How much of the fingers' way down the camera cannot see, because another object stands in front of it.

:mod:`app.core.finger_volume` looks for object points inside the fingers' volumes, among the points the camera
sees. A point the camera does not see is not there for it: the space behind a tall neighbour, along the camera's
rays, reads as free. Seen obliquely (a robot's head camera is tilted by tens of degrees) that space is large: a box
20 cm tall hides the table behind it for 20 cm × tan 24° ≈ 9 cm from a camera 24° off vertical. A cylinder standing
there shows only its top, and a grasp on it sends one finger down into space that may be the box's own back.

This check samples each finger's box, the gripper fully open, on a regular grid (as :mod:`app.core.finger_volume`
places it: ``max_opening / 2`` to ``max_opening / 2 + thickness`` along the closing axis on each side, the plate's
width across it, from the fingertips' height to a finger's length above them) and projects each sample into the
frame. A sample is **unseen** when the pixel it projects to belongs to another object (``hidden_by``) and that
pixel's depth is nearer the camera than the sample by more than ``tolerance_m``: the camera's ray stopped at the
other object before it reached the sample. The **unseen share** is the fraction of the samples that are unseen.

Only other objects hide anything here: the grasped object's own far side hides the space behind it from an oblique
camera on every grasp, and what lies there is the table the fingers stop above.

Frames and units: the camera optical frame (metres, x right, y down, z forward) and the support plane's ``up``
(its unit normal towards the camera) and ``origin_height`` (``up`` · a point of it), as in
:mod:`app.core.grasp_checks`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.core.finger_volume import FingerGeometry
from app.core.rgbd import CameraIntrinsics

#: Samples across each finger's thickness (along the closing axis) and across its plate.
SAMPLES_ACROSS = 3
#: Spacing of the samples up a finger, metres: finer than a pixel's footprint buys nothing at a few pixels a cm.
HEIGHT_STEP_M = 0.005


@dataclass(frozen=True, eq=False)
class DepthView:
    """What the camera saw: ``depth_m`` (H, W) camera z in metres (NaN without depth), its ``intrinsics``, and
    ``hidden_by`` (H, W) the pixels of the objects that can hide a finger (every object but the grasped one)."""

    depth_m: NDArray[np.floating]
    intrinsics: CameraIntrinsics
    hidden_by: NDArray[np.bool_]


def finger_samples(fingers: FingerGeometry, finger_length_m: float) -> NDArray[np.float64]:
    """(k, 3) the sample offsets of both fingers' boxes: along the closing axis (metres, signed), across it, and
    height above the fingertips (from ``obstacle_height_m`` up to ``finger_length_m``)."""
    half = fingers.max_opening_m / 2
    along = half + fingers.thickness_m * np.linspace(0.0, 1.0, SAMPLES_ACROSS)
    along = np.concatenate([along, -along])
    across = fingers.plate_width_m / 2 * np.linspace(-1.0, 1.0, SAMPLES_ACROSS)
    rise = max(finger_length_m - fingers.obstacle_height_m, 0.0)
    heights = fingers.obstacle_height_m + np.linspace(0.0, rise, max(2, math.ceil(rise / HEIGHT_STEP_M) + 1))
    s, t, h = np.meshgrid(along, across, heights, indexing="ij")
    return np.stack([s.ravel(), t.ravel(), h.ravel()], axis=1)


def unseen_shares(
    view: DepthView,
    up: NDArray[np.float64],
    origin_height: float,
    grasp_points: NDArray[np.float64],
    axes: NDArray[np.float64],
    tips_m: NDArray[np.float64],
    fingers: FingerGeometry,
    finger_length_m: float,
    tolerance_m: float,
) -> NDArray[np.float64]:
    """(m,) each candidate's unseen share (see the module docstring), for grasp points ``grasp_points`` (m, 3) and
    closing axes ``axes`` (m, 3, unit, perpendicular to ``up``), camera optical frame, with its fingertips at
    heights ``tips_m`` (m,) metres above the support (a sample with no finite place counts as seen)."""
    m = grasp_points.shape[0]
    if m == 0:
        return np.zeros(0)
    offsets = finger_samples(fingers, finger_length_m)  # (k, 3)
    across = np.cross(up, axes)
    lift = tips_m - (grasp_points @ up - origin_height)  # from the grasp point's height to the fingertips'
    points = (
        grasp_points[:, None, :]
        + offsets[None, :, 0:1] * axes[:, None, :]
        + offsets[None, :, 1:2] * across[:, None, :]
        + (lift[:, None, None] + offsets[None, :, 2:3]) * up
    )  # (m, k, 3)
    z = points[..., 2]
    k = view.intrinsics
    h, w = view.hidden_by.shape
    in_front = np.isfinite(points).all(axis=-1) & (z > 1e-6)
    safe_z = np.where(in_front, z, 1.0)
    u_m = np.where(in_front, k.fx * points[..., 0] / safe_z + k.cx, -1.0)
    v_m = np.where(in_front, k.fy * points[..., 1] / safe_z + k.cy, -1.0)
    inside = in_front & (u_m > -0.5) & (u_m < w - 0.5) & (v_m > -0.5) & (v_m < h - 0.5)
    u = np.where(inside, np.rint(u_m), 0).astype(np.intp)
    v = np.where(inside, np.rint(v_m), 0).astype(np.intp)
    flat = np.where(inside, v * w + u, 0)
    seen_depth = view.depth_m.ravel()[flat].astype(np.float64)
    unseen = inside & view.hidden_by.ravel()[flat] & (seen_depth < z - tolerance_m)  # NaN depth compares False
    return unseen.mean(axis=1)
