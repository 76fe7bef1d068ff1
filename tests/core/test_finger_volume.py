"""The fingers' volumes in 3-D (app/core/finger_volume.py): clouds of known points in the support plane's frame,
and a ray-cast scene whose pad band misses what the fingers meet (tests/scene_geometry.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.finger_volume import (
    FingerGeometry,
    ObjectCloud,
    finger_volume_clearance,
    grouped_percentile,
    lateral_basis,
)
from app.core.grasp_checks import CheckConfig, check_grasps
from app.core.gripper import Gripper
from app.core.strip_profile import ObjectShape
from tests.scene_geometry import Box, box_scene, pixel_of, px_per_m

RETHINK = Gripper.preset("rethink_electric")
#: A camera looking straight down (−z) from 0.7 m: up (towards the camera) is −z of its optical frame.
UP = np.array([0.0, 0.0, -1.0])
TABLE_Z_M = 0.7
FINGERS = FingerGeometry(
    max_opening_m=0.08,
    plate_width_m=0.008,
    thickness_m=0.01,
    grasp_depth_m=0.025,
    tip_clearance_m=0.005,
    obstacle_height_m=0.003,
)


def _column(x_m: float, y_m: float, top_m: float, *, half_m: float = 0.002) -> np.ndarray:
    """Points (camera frame) filling a thin upright post at table (x, y), 0 to ``top_m`` high."""
    xs, ys, hs = np.meshgrid(
        np.linspace(x_m - half_m, x_m + half_m, 3),
        np.linspace(y_m - half_m, y_m + half_m, 3),
        np.linspace(0, top_m, 30),
    )
    return np.stack([xs.ravel(), ys.ravel(), TABLE_Z_M - hs.ravel()], axis=1)


def _block(width_m: float, top_m: float) -> np.ndarray:
    """Points of a block centred at the origin, ``width_m`` along x, 2 cm along y, 0 to ``top_m`` high."""
    xs, ys, hs = np.meshgrid(np.linspace(-width_m / 2, width_m / 2, 21), np.linspace(-0.01, 0.01, 5), [top_m])
    return np.stack([xs.ravel(), ys.ravel(), TABLE_Z_M - hs.ravel()], axis=1)


def _clearance(points: np.ndarray, width_m: float, angle_rad: float = 0.0) -> tuple[float, float]:
    cloud = ObjectCloud.around(points, UP, -TABLE_Z_M)
    grasp = np.array([[0.0, 0.0, TABLE_Z_M - 0.05]])
    axis = np.array([[math.cos(angle_rad), math.sin(angle_rad), 0.0]])
    clearance, top = finger_volume_clearance(cloud, grasp, axis, np.array([width_m]), FINGERS)
    return float(clearance[0]), float(top[0])


def test_a_block_between_the_open_fingers_leaves_its_margin_to_each_side() -> None:
    clearance, top = _clearance(_block(0.05, 0.05), 0.05)
    assert top == pytest.approx(0.05)
    assert clearance == pytest.approx((0.08 - 0.05) / 2, abs=1e-6)


@pytest.mark.parametrize(("post_x_m", "expected_m"), [(0.044, -0.004), (0.0415, -0.0035), (0.0525, 0.0005)])
def test_a_post_in_a_fingers_volume_gives_its_depth_in_it_as_a_negative_clearance(
    post_x_m: float, expected_m: float
) -> None:
    # The finger spans 4.0–5.0 cm from the centre along the axis; the post is 4 mm thick: the clearance is how far
    # its deepest point lies inside, to the finger's nearer face.
    points = np.concatenate([_block(0.05, 0.05), _column(post_x_m, 0.0, 0.12)])
    clearance, _ = _clearance(points, 0.05)
    assert clearance == pytest.approx(expected_m, abs=1e-6)


def test_what_the_fingertips_pass_over_and_what_lies_beside_the_plate_are_no_obstacles() -> None:
    low = _column(0.045, 0.0, 0.02)  # under the fingertips (5 - 2.5 cm) and its obstacle margin
    beside = _column(0.045, 0.012, 0.12)  # 1.2 cm across the axis, beyond the 8 mm plate
    clearance, _ = _clearance(np.concatenate([_block(0.05, 0.05), low, beside]), 0.05)
    assert clearance == pytest.approx(0.015, abs=1e-6)
    # Turned a quarter, the fingers close along y, and the tall post is at 4.5 cm beside them, not in their way.
    clearance, _ = _clearance(np.concatenate([_block(0.02, 0.05), _column(0.045, 0.0, 0.12)]), 0.02, math.pi / 2)
    assert clearance > 0


def test_nothing_near_the_fingers_is_an_infinite_clearance_and_nothing_between_them_no_top() -> None:
    cloud = ObjectCloud.around(np.empty((0, 3)), UP, -TABLE_Z_M)
    clearance, top = finger_volume_clearance(cloud, np.zeros((1, 3)), np.array([[1.0, 0, 0]]), np.ones(1), FINGERS)
    assert clearance[0] == np.inf and np.isnan(top[0])


def test_the_lateral_basis_is_orthonormal_and_perpendicular_to_up() -> None:
    for up in (UP, np.array([0.0, 0.6, -0.8]), np.array([1.0, 0.0, 0.0])):
        basis = lateral_basis(up)
        assert basis @ basis.T == pytest.approx(np.eye(2))
        assert basis @ up == pytest.approx(np.zeros(2))


def test_grouped_percentile_is_numpys_over_each_groups_values() -> None:
    rng = np.random.default_rng(0)
    values, groups = rng.normal(size=200), rng.integers(0, 6, size=200)
    groups[groups == 2] = 3  # group 2 has no values
    got = grouped_percentile(values, groups, 7, 95.0)
    for g in range(7):
        kept = values[groups == g]
        assert np.isnan(got[g]) if kept.size == 0 else got[g] == pytest.approx(np.percentile(kept, 95.0))
    assert np.isnan(grouped_percentile(np.empty(0), np.empty(0, np.intp), 3, 50.0)).all()


def merged_tall_box_scene():
    """A tall box (8 × 3 cm, 15 cm high) between two low ones that touch it, one mask for the three (the
    foreground cannot part them), seen at 30°; a rectangle closing along the tall box's length, near its end."""
    boxes = [
        Box((0.0, 0.0), (0.08, 0.03), 0.15),
        Box((0.0, -0.04), (0.05, 0.05), 0.04),
        Box((0.0, 0.04), (0.05, 0.05), 0.04),
    ]
    frame, labels = box_scene(boxes, tilt_deg=30.0)
    x, y = pixel_of((0.03, 0.025, 0.1), tilt_deg=30.0)
    depth = float(frame.depth_m[round(y), round(x)])
    rectangle = np.array([[x, y, 0.0, 0.04 * px_per_m(depth), 0.008 * px_per_m(depth)]])
    return frame, labels > 0, rectangle


def test_seen_obliquely_a_finger_the_band_finds_free_meets_a_tall_box_in_3d_and_is_vetoed() -> None:
    """The band's slab misses part of the tall box, which the open fingers straddle: in 3-D its ends are inside
    them (a simulated cereal box, whose top a finger came to rest on, on the tuning tables)."""
    frame, objects, rectangle = merged_tall_box_scene()
    vetoing = CheckConfig(finger_volume_veto=True)
    check = check_grasps(frame, ObjectShape.of(objects), objects, rectangle, RETHINK, vetoing).checks[0]
    assert check.clearance_m is not None and check.clearance_m > 0
    assert check.finger_volume_clearance_m is not None and check.finger_volume_clearance_m < 0
    assert check.vetoed is not None and "3-D" in check.vetoed
    # Without the veto the measurement is still reported, and the grasp passes; the default vetoes it. (The grasp
    # also closes near the merged blob's end, so the across-offset veto is turned off too, to leave this one.)
    passing = CheckConfig(finger_volume_veto=False, across_offset_veto=False)
    kept = check_grasps(frame, ObjectShape.of(objects), objects, rectangle, RETHINK, passing).checks[0]
    default = check_grasps(frame, ObjectShape.of(objects), objects, rectangle, RETHINK).checks[0]
    assert default.vetoed == check.vetoed
    assert kept.vetoed is None and kept.finger_volume_clearance_m == pytest.approx(check.finger_volume_clearance_m)


def test_a_neighbour_the_band_sees_in_the_way_is_in_the_fingers_volume_too() -> None:
    boxes = [Box((0.0, 0.0), (0.04, 0.04), 0.05), Box((0.044, 0.016), (0.008, 0.028), 0.15)]
    frame, labels = box_scene(boxes, tilt_deg=30.0)
    x, y = pixel_of((0.0, 0.0, 0.05), tilt_deg=30.0)
    scale = px_per_m(0.65)
    rectangle = np.array([[x, y, 0.0, 0.075 * scale, 0.008 * scale]])
    check = check_grasps(frame, ObjectShape.of(labels == 1), labels > 0, rectangle, RETHINK).checks[0]
    # The finger's inner face is 3.95 cm out, the neighbour's near side 4.0 cm: 5 mm in, by both measures.
    assert check.clearance_m == pytest.approx(-0.005, abs=0.002)
    assert check.finger_volume_clearance_m == pytest.approx(-0.005, abs=0.002)
