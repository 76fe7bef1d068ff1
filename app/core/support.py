"""The support surface (the table) in a depth image, and its outline: where an object may stand.

A table seen by a depth camera is the largest region over which depth changes smoothly: between neighbouring pixels
it steps by at most ``STEP_ABS_M`` + ``STEP_REL`` × z (the slope of a table seen at a grazing angle, at the
resolution it is measured at), while the table's edge against the floor beyond it, or against anything that is
not on it, is a jump of decimetres. So the surface is the largest 4-connected component of pixels whose steps to
their neighbours are all below that bound, and its **outline** is that component with its holes filled: the
objects standing on the table (whose sides break the smooth region) are inside the outline, and whatever lies
beyond the table's edge — the floor, a person's foot, the wall behind — is not.

This needs no plane: Cornell's depth is a range from the robot base treated as a camera range, whose table is
curved by several centimetres (a RANSAC plane held 30 % of it within 1 cm, a robust quadratic 40–55 %), but still
smooth, and still cut off from the floor by a jump.

A wall standing on the table (Cornell's white board) joins it smoothly along its foot, so it is inside the outline;
with intrinsics, the **surface** proper keeps only the pixels whose normal lies within ``MAX_TILT_DEG`` of the
region's dominant normal (normals from the cloud at a quarter of the resolution given), so that what is *on* the
table can be told from where a wall meets it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from app.core.rgbd import CameraIntrinsics

STEP_ABS_M = 0.02
STEP_REL = 0.01
MAX_TILT_DEG = 35.0
NORMAL_STEP = 4
#: A surface smaller than this share of the image is no support surface (the view is all clutter, or all object).
MIN_SHARE = 0.05


@dataclass(frozen=True, eq=False)
class SupportSurface:
    """``surface`` (H, W) bool: the smooth support region; ``outline``: the same with its holes filled; ``smooth``:
    every pixel that steps to its neighbours by less than the bound (:func:`smooth_pixels`), on the surface or not."""

    surface: NDArray[np.bool_]
    outline: NDArray[np.bool_]
    smooth: NDArray[np.bool_]


def smooth_pixels(depth_m: NDArray[np.floating]) -> NDArray[np.bool_]:
    """(H, W) whether a pixel has depth and steps to each 4-neighbour with depth by less than the bound."""
    z = np.asarray(depth_m, dtype=np.float32)
    valid = np.isfinite(z)
    filled = np.where(valid, z, np.float32(-1e3))  # a missing neighbour is a jump
    step = np.zeros(z.shape, np.float32)
    dx = np.abs(np.diff(filled, axis=1))
    dy = np.abs(np.diff(filled, axis=0))
    np.maximum(step[:, :-1], dx, out=step[:, :-1])
    np.maximum(step[:, 1:], dx, out=step[:, 1:])
    np.maximum(step[:-1], dy, out=step[:-1])
    np.maximum(step[1:], dy, out=step[1:])
    return valid & (step < STEP_ABS_M + STEP_REL * filled)  # filled is z wherever valid


def _coarse_normals(depth_m: NDArray[np.floating], intrinsics: CameraIntrinsics, step: int) -> NDArray[np.float32]:
    """(h, w, 3) unit normals of the cloud sampled every ``step`` pixels (NaN where depth is missing), from the
    cross product of its row and column differences, box-averaged over 3 × 3 samples."""
    z = np.asarray(depth_m[::step, ::step], dtype=np.float32)
    u = (np.arange(z.shape[1], dtype=np.float32) * step - intrinsics.cx) / intrinsics.fx
    v = (np.arange(z.shape[0], dtype=np.float32) * step - intrinsics.cy) / intrinsics.fy
    cloud = np.stack([u[None, :] * z, v[:, None] * z, z], axis=-1)
    along_rows = np.gradient(cloud, axis=1)
    along_cols = np.gradient(cloud, axis=0)
    normals = cv2.blur(np.cross(along_rows, along_cols).astype(np.float32), (3, 3))
    length = np.linalg.norm(normals, axis=-1, keepdims=True)
    return normals / np.where(length > 0, length, np.nan)


def _level_part(
    region: NDArray[np.bool_], depth_m: NDArray[np.floating], intrinsics: CameraIntrinsics
) -> NDArray[np.bool_]:
    """The pixels of ``region`` whose normal is within ``MAX_TILT_DEG`` of the region's dominant normal."""
    normals = _coarse_normals(depth_m, intrinsics, NORMAL_STEP)
    coarse = region[::NORMAL_STEP, ::NORMAL_STEP][: normals.shape[0], : normals.shape[1]]
    picked = normals[coarse & np.isfinite(normals).all(axis=-1)]
    if picked.shape[0] == 0:
        return region
    cos_limit = np.cos(np.radians(MAX_TILT_DEG))
    dominant = picked.mean(axis=0)
    for _ in range(2):  # the mean of the region, then of the pixels near it (a wall pulls the first one)
        dominant /= np.linalg.norm(dominant)
        close = picked[picked @ dominant >= cos_limit]
        if close.shape[0] == 0:
            break
        dominant = close.mean(axis=0)
    dominant /= np.linalg.norm(dominant)
    level = np.nan_to_num(normals @ dominant, nan=0.0) >= cos_limit
    full = cv2.resize(level.view(np.uint8), region.shape[::-1], interpolation=cv2.INTER_NEAREST).view(bool)
    return region & full


def support_surface(depth_m: NDArray[np.floating], intrinsics: CameraIntrinsics | None = None) -> SupportSurface | None:
    """The support surface of a depth image (see the module docstring), ``None`` when no smooth region covers at
    least ``MIN_SHARE`` of it. ``intrinsics`` (of the image as given) split off a wall standing on the surface."""
    smooth = smooth_pixels(depth_m)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(smooth.view(np.uint8), connectivity=4)
    if n <= 1:
        return None
    areas = stats[1:, cv2.CC_STAT_AREA]
    best = int(np.argmax(areas))
    if areas[best] < MIN_SHARE * smooth.size:
        return None
    surface = labels == best + 1
    contours, _ = cv2.findContours(surface.view(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    outline = np.zeros(surface.shape, np.uint8)
    cv2.drawContours(outline, contours, -1, 1, thickness=cv2.FILLED)
    if intrinsics is not None:
        surface = _level_part(surface, depth_m, intrinsics)
    return SupportSurface(surface=surface, outline=outline.view(bool), smooth=smooth)
