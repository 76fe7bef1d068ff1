from __future__ import annotations

import math

import numpy as np
import open3d as o3d
import pytest

from app.core.features.surface import surface_maps
from app.core.rgbd import backproject
from tests.factories import KINECT, SMALL_KINECT, make_scene


def _plane_cloud(normal: np.ndarray, distance_m: float, shape=(60, 80)) -> np.ndarray:
    """Back-project the plane n·p = -d seen by the small Kinect: along each ray p = t r, t = -d / (n·r)."""
    rays = SMALL_KINECT.ray_directions(*shape)
    t = -distance_m / (rays @ normal)
    return (rays * t[..., None]).astype(np.float32)


@pytest.mark.parametrize(
    "normal",
    [
        pytest.param(np.array([0.0, 0.0, -1.0]), id="facing-camera"),
        pytest.param(np.array([0.0, -math.sin(0.5), -math.cos(0.5)]), id="tilted-0.5rad"),
        pytest.param(np.array([0.3, 0.2, -0.93]) / np.linalg.norm([0.3, 0.2, -0.93]), id="oblique"),
    ],
)
def test_plane_has_its_normal_and_no_curvature(normal: np.ndarray) -> None:
    maps = surface_maps(_plane_cloud(normal, 0.8))
    np.testing.assert_allclose(maps.normals.reshape(-1, 3), np.broadcast_to(normal, (60 * 80, 3)), atol=1e-4)
    assert np.nanmax(maps.curvature) < 1e-6
    expected_angle = math.acos(-normal[2])
    np.testing.assert_allclose(maps.view_angle_rad, expected_angle, atol=1e-3)


def test_cylinder_curvature_band() -> None:
    """A cylinder of radius r seen from above: over a patch of half-width a the surface variation is ≈ a²/(30 r²)
    (sagitta u²/2r against two in-plane spreads of a²/3), evaluated here on noise-free depth."""
    h, w, radius, axis_depth = 120, 160, 0.01, 0.4
    rays = SMALL_KINECT.ray_directions(h, w)
    # Ray p = t r hits the cylinder y² + (z - axis_depth)² = radius² (axis along x): solve the quadratic for t.
    a = rays[..., 1] ** 2 + rays[..., 2] ** 2
    b = -2.0 * axis_depth * rays[..., 2]
    c = axis_depth**2 - radius**2
    disc = b**2 - 4 * a * c
    hit = disc > 0
    t = np.where(hit, (-b - np.sqrt(np.where(hit, disc, 0))) / (2 * a), np.nan)
    cloud = (rays * t[..., None]).astype(np.float32)
    maps = surface_maps(cloud)
    top_row = round(SMALL_KINECT.cy)
    band = maps.curvature[top_row, 20:-20]  # along the top line of the cylinder, away from the image border
    half_width_m = 3 * (axis_depth - radius) / SMALL_KINECT.fx
    expected = half_width_m**2 / (30 * radius**2)
    assert np.nanmedian(band) == pytest.approx(expected, rel=0.3)
    # Normals on the top line face the camera.
    np.testing.assert_allclose(maps.normals[top_row, 20:-20, 2], -1.0, atol=1e-3)


def test_missing_points_are_left_out() -> None:
    cloud = _plane_cloud(np.array([0.0, 0.0, -1.0]), 0.8)
    cloud[10:20, 10:20] = np.nan  # a hole
    cloud[40, 40] = np.nan  # an isolated missing point
    maps = surface_maps(cloud)
    assert np.isnan(maps.curvature[10:20, 10:20]).all() and np.isnan(maps.normals[40, 40]).all()
    around = maps.normals[[9, 20, 39, 41], [9, 20, 40, 40]]
    np.testing.assert_allclose(around, [[0, 0, -1]] * 4, atol=1e-4)  # neighbours of holes are still estimated
    sparse = np.full_like(cloud, np.nan)
    sparse[30, 30] = cloud[30, 30]
    assert np.isnan(surface_maps(sparse).curvature).all(), "too few neighbours → unknown"


def test_agrees_with_open3d_knn50_on_a_synthetic_scene() -> None:
    frame = make_scene(3, n_objects=3).sample.frame
    cloud = backproject(frame.depth_m, KINECT)
    maps = surface_maps(cloud)
    valid = np.isfinite(cloud).all(axis=2) & np.isfinite(maps.normals).all(axis=2)
    points = cloud[valid].astype(np.float64)
    reference = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    reference.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(50))
    cos = np.abs((np.asarray(reference.normals) * maps.normals[valid]).sum(axis=1))
    assert np.median(cos) >= 0.95


@pytest.mark.parametrize(
    ("shape", "window", "match"),
    [
        pytest.param((10, 10), 7, "H x W x 3", id="2d"),
        pytest.param((10, 10, 3), 4, "odd", id="even-window"),
    ],
)
def test_bad_arguments(shape: tuple[int, ...], window: int, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        surface_maps(np.zeros(shape, np.float32), window_px=window)
