"""Noise-free RGB-D frames of boxes (and upright cylinders) on a table, ray-cast from a pinhole camera at any tilt:
scenes whose geometry (every object's size and place in metres) is known exactly, for the geometric checks' tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.core.rgbd import CameraIntrinsics, RGBDFrame

KINECT = CameraIntrinsics(525.0, 525.0, 319.5, 239.5)


@dataclass(frozen=True)
class Box:
    """An upright box on the table: centre (x, y) in the table plane, metres; its size along x and y; height."""

    centre_m: tuple[float, float]
    size_m: tuple[float, float]
    height_m: float


@dataclass(frozen=True)
class Cylinder:
    """An upright cylinder on the table: centre (x, y) of its axis in the table plane, radius and height, metres."""

    centre_m: tuple[float, float]
    radius_m: float
    height_m: float


def _cylinder_hit(cylinder: Cylinder, position: NDArray[np.float64], rays: NDArray[np.float64]) -> NDArray[np.float64]:
    """(H, W) the ray parameter of each ray's first hit on the cylinder (its top or its side), inf where none."""
    cx, cy = cylinder.centre_m
    px, py = position[0] - cx, position[1] - cy
    hits = np.full(rays.shape[:2], np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_top = (cylinder.height_m - position[2]) / rays[..., 2]
        on_top = (px + t_top * rays[..., 0]) ** 2 + (py + t_top * rays[..., 1]) ** 2 <= cylinder.radius_m**2
        hits = np.where(on_top & (t_top > 0), t_top, hits)
        a = rays[..., 0] ** 2 + rays[..., 1] ** 2
        b = 2 * (px * rays[..., 0] + py * rays[..., 1])
        c = px**2 + py**2 - cylinder.radius_m**2
        t_side = (-b - np.sqrt(b**2 - 4 * a * c)) / (2 * a)
        z = position[2] + t_side * rays[..., 2]
        on_side = np.isfinite(t_side) & (t_side > 0) & (z >= 0) & (z <= cylinder.height_m)
    return np.where(on_side & (t_side < hits), t_side, hits)


def _camera_rays(intrinsics: CameraIntrinsics, height: int, width: int) -> NDArray[np.float64]:
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    return np.stack([(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, np.ones_like(u)], -1)


def box_scene(
    boxes: list[Box | Cylinder],
    *,
    distance_m: float = 0.7,
    tilt_deg: float = 0.0,
    intrinsics: CameraIntrinsics = KINECT,
    shape: tuple[int, int] = (480, 640),
) -> tuple[RGBDFrame, NDArray[np.int32]]:
    """The frame (camera z depth, grey table, coloured boxes) and its object labels (0 table, k box k) of a camera
    ``distance_m`` from the table's origin along its optical axis, tilted ``tilt_deg`` about the camera's x axis
    (0: looking straight down). World: table z = 0, z up; the camera's image x runs along world x."""
    h, w = shape
    tilt = np.radians(tilt_deg)
    # Camera axes in the world: x along world x; z (the view) down and tilted towards +y; y = z × x.
    z_axis = np.array([0.0, np.sin(tilt), -np.cos(tilt)])
    x_axis = np.array([1.0, 0.0, 0.0])
    y_axis = np.cross(z_axis, x_axis)
    rotation = np.column_stack([x_axis, y_axis, z_axis])  # camera → world
    position = -distance_m * z_axis
    rays = _camera_rays(intrinsics, h, w) @ rotation.T  # world directions, camera z = 1
    t_best = np.full((h, w), np.inf)
    labels = np.zeros((h, w), np.int32)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_table = -position[2] / rays[..., 2]
    t_best = np.where(t_table > 0, t_table, np.inf)
    for k, box in enumerate(boxes, 1):
        if isinstance(box, Cylinder):
            t = _cylinder_hit(box, position, rays)
            hit = t < t_best
            t_best = np.where(hit, t, t_best)
            labels = np.where(hit, k, labels)
            continue
        low = np.array([box.centre_m[0] - box.size_m[0] / 2, box.centre_m[1] - box.size_m[1] / 2, 0.0])
        high = np.array([box.centre_m[0] + box.size_m[0] / 2, box.centre_m[1] + box.size_m[1] / 2, box.height_m])
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = (low - position) / rays
            t1 = (high - position) / rays
        near = np.nanmax(np.minimum(t0, t1), axis=-1)
        far = np.nanmin(np.maximum(t0, t1), axis=-1)
        hit = (near <= far) & (near > 0) & (near < t_best)
        t_best = np.where(hit, near, t_best)
        labels = np.where(hit, k, labels)
    depth = np.where(np.isfinite(t_best), t_best, np.nan).astype(np.float32)  # t along rays with camera z = 1
    rgb = np.full((h, w, 3), 200, np.uint8)
    palette = np.array([[200, 200, 200], [40, 90, 170], [170, 60, 40], [60, 150, 60]], np.uint8)
    rgb[:] = palette[np.minimum(labels, 3)]
    return RGBDFrame(rgb=rgb, depth_m=depth, intrinsics=intrinsics), labels


def pixel_of(point_m: tuple[float, float, float], *, distance_m: float = 0.7, tilt_deg: float = 0.0):
    """The pixel (x, y) of a world point (metres) in :func:`box_scene`'s camera."""
    tilt = np.radians(tilt_deg)
    z_axis = np.array([0.0, np.sin(tilt), -np.cos(tilt)])
    x_axis = np.array([1.0, 0.0, 0.0])
    y_axis = np.cross(z_axis, x_axis)
    camera = np.array([x_axis, y_axis, z_axis]) @ (np.asarray(point_m) + distance_m * z_axis)
    k = KINECT
    return float(k.fx * camera[0] / camera[2] + k.cx), float(k.fy * camera[1] / camera[2] + k.cy)


def px_per_m(depth_m: float, intrinsics: CameraIntrinsics = KINECT) -> float:
    """Pixels per metre at camera z ``depth_m``."""
    return intrinsics.fx / depth_m
