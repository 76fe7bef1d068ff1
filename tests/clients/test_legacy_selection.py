"""The demo client's earlier re-ranking of the top-k (:mod:`clients.legacy_selection`) on a synthetic frame: a camera
0.8 m straight above a table, a 3 × 10 cm block 4 cm tall standing on it."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from clients.grasp_client import Grasp
from clients.grasp_selection import TableView
from clients.legacy_selection import assess, top_centroid
from clients.legacy_selection import choose_by_centring as choose

SIZE = 240
F = 500.0
INTRINSICS = (F, F, (SIZE - 1) / 2, (SIZE - 1) / 2)
CAMERA_HEIGHT_M = 0.8
#: Optical → base: x right = base x, y down = base −y, z forward = base −z; the table at base z = 0.
CAMERA_TO_BASE = np.array(
    [[1.0, 0, 0, 0], [0, -1.0, 0, 0], [0, 0, -1.0, CAMERA_HEIGHT_M], [0, 0, 0, 1.0]], dtype=np.float64
)
BLOCK_M = (0.03, 0.10, 0.04)  # across x, along y, tall


def frame(block_m: tuple[float, float, float] = BLOCK_M) -> tuple:
    depth = np.full((SIZE, SIZE), CAMERA_HEIGHT_M, np.float32)
    top = CAMERA_HEIGHT_M - block_m[2]
    rows, cols = np.indices(depth.shape)
    x = (cols - INTRINSICS[2]) / F * top
    y = -(rows - INTRINSICS[3]) / F * top
    depth[(np.abs(x) < block_m[0] / 2) & (np.abs(y) < block_m[1] / 2)] = top
    return np.zeros((SIZE, SIZE, 3), np.uint8), depth, INTRINSICS, CAMERA_TO_BASE


def pixel(x_m: float, y_m: float) -> tuple[float, float]:
    top = CAMERA_HEIGHT_M - BLOCK_M[2]
    return INTRINSICS[2] + x_m * F / top, INTRINSICS[3] - y_m * F / top


def grasp(x_m: float, y_m: float, angle_rad: float, probability: float = 0.6, opening_px: float = 40.0) -> Grasp:
    x, y = pixel(x_m, y_m)
    return Grasp(x, y, angle_rad, opening_px, 8.0, np.zeros((4, 2)), probability)


def answer(*grasps: Grasp) -> SimpleNamespace:
    pose = SimpleNamespace(position_m=np.zeros(3), closing_axis=np.array([0.0, 1.0, 0.0]), opening_m=0.05)
    return SimpleNamespace(grasps=grasps, best=grasps[0], pose_base=pose)


def test_the_table_and_the_object_are_found_in_the_frame() -> None:
    _, depth, intrinsics, camera_to_base = frame()
    view = TableView.from_capture(depth, intrinsics, camera_to_base)
    assert view.table_z == pytest.approx(0.0, abs=1e-3)
    points = view.object_points()
    assert points[:, 2].min() == pytest.approx(BLOCK_M[2], abs=1e-3)
    assert np.abs(top_centroid(points)[:2]).max() < 2e-3


def test_chooses_the_centred_grasp_across_the_narrow_side_and_recentres_it() -> None:
    result = answer(
        grasp(0.0, 0.0, math.pi / 2, probability=0.7),  # along the 10 cm side: wider than the gripper opens
        grasp(0.0, 0.045, 0.0, probability=0.7),  # across the narrow side, at the tip
        grasp(0.06, 0.0, 0.0, probability=0.7),  # beside the block: air
        grasp(0.008, 0.002, 0.0, probability=0.6),  # across the narrow side, 8 mm off along the closing axis
    )
    chosen = choose(frame(), result)
    assert chosen.index == 3, chosen.reason
    assert np.abs(chosen.position_m[:2]).max() < 3e-3  # recentred on the block's middle
    assert chosen.position_m[2] == pytest.approx(BLOCK_M[2], abs=1e-3)
    assert abs(chosen.closing_axis[0]) == pytest.approx(1.0, abs=1e-3)
    assert chosen.opening_m == pytest.approx(BLOCK_M[0], abs=4e-3)


def test_says_why_a_rectangle_is_refused() -> None:
    view = TableView.from_capture(*frame()[1:])
    points = view.object_points()
    centroid = top_centroid(points)
    assert assess(view, grasp(0.0, 0.0, math.pi / 2), points, centroid)[1].startswith("the object is")
    assert assess(view, grasp(0.06, 0.0, 0.0), points, centroid)[1] == "beside the object"


def test_falls_back_to_the_service_pose_when_nothing_fits() -> None:
    chosen = choose(frame(), answer(grasp(0.0, 0.0, math.pi / 2), grasp(0.06, 0.0, 0.0)))
    assert chosen.index is None
    assert chosen.reason.startswith("fallback")


def test_of_two_grasps_through_the_middle_the_narrower_wins() -> None:
    # A 3 × 5.5 cm block: the gripper spans either side, and both grasps close through its centre.
    block = (0.03, 0.055, 0.04)
    result = answer(
        grasp(0.0, 0.0, math.pi / 2, probability=0.7),  # along the 5.5 cm side, first and as probable
        grasp(0.0, 0.0, 0.0, probability=0.7),  # across the 3 cm side
    )
    chosen = choose(frame(block), result)
    assert chosen.index == 1, chosen.reason
    assert chosen.opening_m == pytest.approx(block[0], abs=4e-3)
