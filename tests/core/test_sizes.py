from __future__ import annotations

from collections.abc import Sequence
from contextlib import AbstractContextManager, nullcontext
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from app.core.features.geometry import rectangle_size_m
from app.core.gripper import Gripper
from app.core.rgbd import CameraIntrinsics
from app.core.sizes import GRIPPER_OPENINGS, MIN_SIDE_PX, SizePlan, gripper_sizes, search_sizes, within_gripper


def positive_sizes(seed: int, n: int = 101) -> NDArray[np.float64]:
    """(n, 2) openings 0..100 px and jaws 10..20 px in shuffled order, so percentile p is p and 10 + p/10."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.permutation(np.linspace(0, 100, n)), rng.permutation(np.linspace(10, 20, n))])


@pytest.mark.parametrize(
    ("openings", "jaws"),
    [
        pytest.param((10, 37, 63, 90), (25, 75), id="thesis-defaults"),
        pytest.param((50,), (50,), id="medians"),
        pytest.param((0, 100), (10, 50, 90), id="ends"),
    ],
)
def test_search_sizes_every_pair(openings: Sequence[float], jaws: Sequence[float]) -> None:
    sizes = search_sizes(positive_sizes(0), openings, jaws)
    expected = np.array([[o, 10 + j / 10] for o in openings for j in jaws], dtype=np.float64)
    assert sizes.shape == (len(openings) * len(jaws), 2)
    np.testing.assert_allclose(sizes, expected, rtol=0, atol=1e-9)


def test_search_sizes_defaults_give_eight_sizes() -> None:
    assert search_sizes(positive_sizes(1)).shape == (8, 2)


FRANKA = Gripper.preset("franka_hand")  # 0-0.08 m, plates 0.02 m
RETHINK = Gripper.preset("rethink_electric")  # 0.0145-0.079 m, plates 0.008 m


@pytest.mark.parametrize(
    ("gripper", "px_per_m", "smallest_opening_px", "expected_jaw", "expected_widest", "expected_narrowest"),
    [
        pytest.param(FRANKA, 750.0, 10.0, 15.0, 60.0, 10.0, id="franka-labels-narrowest"),
        pytest.param(RETHINK, 750.0, 8.0, 6.0, 59.25, 10.875, id="rethink-own-narrowest"),
        pytest.param(RETHINK, 1000.0, 20.0, 8.0, 79.0, 20.0, id="rethink-close"),
        pytest.param(FRANKA, 100.0, 4.0, MIN_SIDE_PX, 8.0, MIN_SIDE_PX, id="far-min-side"),
        pytest.param(FRANKA, 750.0, 100.0, 15.0, 60.0, 60.0, id="labels-wider-than-gripper"),
        pytest.param(FRANKA, 50.0, 2.0, MIN_SIDE_PX, MIN_SIDE_PX, MIN_SIDE_PX, id="all-below-min-side"),
    ],
)
def test_gripper_sizes(
    gripper: Gripper,
    px_per_m: float,
    smallest_opening_px: float,
    expected_jaw: float,
    expected_widest: float,
    expected_narrowest: float,
) -> None:
    sizes = gripper_sizes(gripper, px_per_m, smallest_opening_px)
    openings, jaws = sizes[:, 0], sizes[:, 1]
    assert sizes.shape == ((GRIPPER_OPENINGS if expected_widest > expected_narrowest else 1), 2)
    np.testing.assert_allclose(jaws, expected_jaw, rtol=1e-12)
    assert openings[-1] == pytest.approx(expected_widest, rel=1e-12)
    assert openings[0] == pytest.approx(expected_narrowest, rel=1e-12)
    assert (np.diff(openings) > 0).all()
    assert openings[0] >= min(smallest_opening_px, expected_widest)
    assert (sizes >= MIN_SIDE_PX).all()
    SizePlan(sizes, "gripper")  # a valid plan


def test_gripper_openings_are_equal_ratios() -> None:
    openings = gripper_sizes(FRANKA, 750.0, 10.0)[:, 0]
    ratios = openings[1:] / openings[:-1]
    np.testing.assert_allclose(ratios, (60.0 / 10.0) ** (1 / (GRIPPER_OPENINGS - 1)), rtol=1e-12)


@pytest.mark.parametrize(
    ("sizes", "outcome"),
    [
        pytest.param([[10.0, 5.0]], nullcontext(), id="one-size"),
        pytest.param([[10.0, 5.0], [40.0, 20.0]], nullcontext(), id="two-sizes"),
        pytest.param(np.zeros((0, 2)), pytest.raises(ValueError, match="non-empty"), id="empty"),
        pytest.param([10.0, 5.0], pytest.raises(ValueError, match="shape"), id="one-d"),
        pytest.param([[10.0, 5.0, 3.0]], pytest.raises(ValueError, match="shape"), id="three-columns"),
        pytest.param([[10.0, 0.0]], pytest.raises(ValueError, match="positive"), id="zero"),
        pytest.param([[-10.0, 5.0]], pytest.raises(ValueError, match="positive"), id="negative"),
        pytest.param([[np.nan, 5.0]], pytest.raises(ValueError, match="positive"), id="nan"),
    ],
)
def test_size_plan_validation(sizes: Any, outcome: AbstractContextManager[Any]) -> None:
    with outcome:
        plan = SizePlan(np.asarray(sizes, dtype=np.float64), "labels")
        assert plan.source == "labels"


@pytest.mark.parametrize(
    ("sizes", "expected_margin_px"),
    [
        pytest.param([[30.0, 40.0]], 25 + 4, id="3-4-5"),
        pytest.param([[3.0, 4.0]], 3 + 4, id="rounds-up"),
        # The widest opening and the longest jaw, even from different sizes: ceil(hypot(50, 50) / 2) = 36.
        pytest.param([[10.0, 50.0], [50.0, 10.0]], 36 + 4, id="largest-per-side"),
    ],
)
def test_margin_px(sizes: list[list[float]], expected_margin_px: int) -> None:
    assert SizePlan(np.asarray(sizes), "labels").margin_px == expected_margin_px


CAMERA = CameraIntrinsics(fx=500.0, fy=500.0, cx=100.0, cy=100.0)


def _plane(z_m: float) -> NDArray[np.float32]:
    return np.full((200, 200), z_m, np.float32)


@pytest.mark.parametrize(
    ("z_m", "opening_px", "jaw_px", "expected_opening_px", "expected_jaw_px"),
    [
        # 0.05 m at 1 m and f = 500 px spans 25 px; the plate's 0.02 m spans 10 px.
        pytest.param(1.0, 40.0, 16.0, 25.0, 10.0, id="longer-than-gripper-shortened"),
        pytest.param(1.0, 20.0, 8.0, 20.0, 8.0, id="within-gripper-kept"),
        pytest.param(2.0, 40.0, 16.0, 12.5, 6.0, id="farther-fewer-pixels-plate-at-floor"),
    ],
)
def test_within_gripper_at_the_rectangles_depth(
    z_m: float, opening_px: float, jaw_px: float, expected_opening_px: float, expected_jaw_px: float
) -> None:
    gripper = Gripper(max_opening_m=0.05, plate_width_m=0.02)
    params = np.array([[100.0, 100.0, 0.3, opening_px, jaw_px]])
    limited = within_gripper(params, gripper, _plane(z_m), CAMERA, fallback_px=(99.0, 99.0))
    np.testing.assert_allclose(limited[0, 3:5], [expected_opening_px, expected_jaw_px], rtol=1e-6)
    np.testing.assert_array_equal(limited[0, :3], params[0, :3])
    opening_m = rectangle_size_m(limited, _plane(z_m), CAMERA)[0, 0]
    assert opening_m <= gripper.max_opening_m + 1e-9


def test_within_gripper_without_depth_uses_the_fallback() -> None:
    gripper = Gripper(max_opening_m=0.05, plate_width_m=0.02)
    params = np.array([[100.0, 100.0, 0.0, 40.0, 16.0]])
    depth = np.full((200, 200), np.nan, np.float32)
    limited = within_gripper(params, gripper, depth, CAMERA, fallback_px=(30.0, 12.0))
    np.testing.assert_array_equal(limited[0, 3:5], [30.0, 12.0])
