from __future__ import annotations

import math
from contextlib import nullcontext

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from app.core.rectangles import (
    GraspRectangle,
    angle_difference,
    corners_many,
    iou_many,
    normalise_angle,
    rectangles_to_array,
)
from app.errors import InvalidRectangleError

SQUARE = GraspRectangle(50.0, 50.0, 0.0, 10.0, 10.0)


@pytest.mark.parametrize(
    ("a", "b", "expected_iou"),
    [
        pytest.param(SQUARE, SQUARE, 1.0, id="identical"),
        pytest.param(SQUARE, GraspRectangle(80.0, 50.0, 0.0, 10.0, 10.0), 0.0, id="disjoint"),
        # 10x10 squares shifted by 5 px: intersection 50, union 150.
        pytest.param(SQUARE, GraspRectangle(55.0, 50.0, 0.0, 10.0, 10.0), 1 / 3, id="half-shift"),
        # A 20x10 bar and the same bar turned 90°: the cross overlaps in a 10x10 square, union 300.
        pytest.param(
            GraspRectangle(0, 0, 0.0, 20, 10),
            GraspRectangle(0, 0, math.pi / 2 - 1e-12, 20, 10),
            1 / 3,
            id="cross",
        ),
        # A square turned 45° inside its own circle: the octagon's area is 2(√2-1)·100 / (200 - that).
        pytest.param(
            SQUARE,
            GraspRectangle(50.0, 50.0, math.pi / 4, 10.0, 10.0),
            (200 * (math.sqrt(2) - 1)) / (200 - 200 * (math.sqrt(2) - 1)),
            id="rotated-45",
        ),
    ],
)
def test_iou(a: GraspRectangle, b: GraspRectangle, expected_iou: float) -> None:
    assert a.iou(b) == pytest.approx(expected_iou, abs=1e-9)
    assert b.iou(a) == pytest.approx(expected_iou, abs=1e-9)


@pytest.mark.parametrize(
    ("truth", "max_angle_deg", "min_iou", "expected"),
    [
        pytest.param(SQUARE, 30, 0.25, True, id="identical"),
        pytest.param(GraspRectangle(50, 50, math.pi / 2 - 1e-9, 10, 10), 30, 0.25, False, id="90-deg-apart"),
        pytest.param(GraspRectangle(50, 50, math.radians(25), 10, 10), 30, 0.25, True, id="25-deg-ok"),
        pytest.param(GraspRectangle(50, 50, math.radians(25), 10, 10), 20, 0.30, False, id="25-deg-thesis"),
        pytest.param(GraspRectangle(55, 50, 0.0, 10, 10), 30, 0.25, True, id="iou-one-third"),
        pytest.param(GraspRectangle(57, 50, 0.0, 10, 10), 30, 0.25, False, id="iou-too-low"),
        pytest.param(GraspRectangle(50, 50, math.radians(-179), 10, 10), 30, 0.25, True, id="half-turn-symmetric"),
    ],
)
def test_matches(truth: GraspRectangle, max_angle_deg: float, min_iou: float, expected: bool) -> None:
    assert SQUARE.matches(truth, max_angle_deg=max_angle_deg, min_iou=min_iou) is expected


@pytest.mark.parametrize(
    ("angle", "expected"),
    [
        pytest.param(0.0, 0.0, id="zero"),
        pytest.param(math.pi / 2, -math.pi / 2, id="plus-half-pi-wraps"),
        pytest.param(-math.pi / 2, -math.pi / 2, id="minus-half-pi-kept"),
        pytest.param(math.pi, 0.0, id="half-turn"),
        pytest.param(3 * math.pi / 4, -math.pi / 4, id="three-quarter"),
        pytest.param(-3 * math.pi / 4, math.pi / 4, id="minus-three-quarter"),
        pytest.param(math.pi / 2 - 1e-12, math.pi / 2 - 1e-12, id="just-below-half-pi"),
    ],
)
def test_normalise_angle(angle: float, expected: float) -> None:
    result = normalise_angle(angle)
    assert -math.pi / 2 <= result < math.pi / 2
    assert result == pytest.approx(expected, abs=1e-9)
    assert GraspRectangle(0, 0, angle, 2, 1).angle == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize(
    ("a", "b", "expected_deg"),
    [
        pytest.param(math.radians(89), math.radians(-89), 2.0, id="across-wrap"),
        pytest.param(0.0, math.pi / 2, 90.0, id="perpendicular"),
        pytest.param(math.radians(10), math.radians(190), 0.0, id="half-turn"),
        pytest.param(math.radians(-80), math.radians(30), 70.0, id="seventy"),
    ],
)
def test_angle_difference(a: float, b: float, expected_deg: float) -> None:
    assert math.degrees(angle_difference(a, b)) == pytest.approx(expected_deg, abs=1e-9)


@pytest.mark.parametrize(
    ("corners", "outcome"),
    [
        pytest.param([[0, 0], [10, 0], [10, 5], [0, 5]], nullcontext(), id="valid"),
        pytest.param(
            [[0, 0], [0, 0], [0, 0], [0, 0]],
            pytest.raises(InvalidRectangleError, match="degenerate"),
            id="all-same-point",
        ),
        pytest.param(
            [[0, 0], [10, 0], [10, 0], [0, 0]],
            pytest.raises(InvalidRectangleError, match="degenerate"),
            id="zero-jaw",
        ),
        pytest.param([[0, 0], [10, 0], [10, 5]], pytest.raises(InvalidRectangleError, match="4"), id="three-vertices"),
        pytest.param(
            [[np.nan, 0], [10, 0], [10, 5], [0, 5]],
            pytest.raises(InvalidRectangleError, match="non-finite"),
            id="nan",
        ),
    ],
)
def test_from_cornell_validation(corners: list[list[float]], outcome) -> None:
    with outcome:
        GraspRectangle.from_cornell(corners)


def test_from_cornell_reads_edge_0_1_as_closing_axis() -> None:
    # The closing edge runs along +y (down the image) and is 40 px; the jaw edge is 10 px.
    rect = GraspRectangle.from_cornell([[100, 100], [100, 140], [90, 140], [90, 100]])
    assert (rect.x, rect.y) == pytest.approx((95.0, 120.0))
    assert rect.angle == pytest.approx(-math.pi / 2)  # +π/2 normalised onto the half-open range
    assert (rect.opening_px, rect.jaw_px) == pytest.approx((40.0, 10.0))


@given(
    x=st.floats(-500, 1500),
    y=st.floats(-500, 1500),
    angle=st.floats(-10, 10),
    opening=st.floats(1, 400),
    jaw=st.floats(1, 400),
)
def test_corners_round_trip(x: float, y: float, angle: float, opening: float, jaw: float) -> None:
    rect = GraspRectangle(x, y, angle, opening, jaw)
    again = GraspRectangle.from_cornell(rect.corners())
    np.testing.assert_allclose(again.corners(), rect.corners(), atol=1e-6)
    assert again.angle == pytest.approx(rect.angle, abs=1e-9)


def test_corners_order_matches_cornell() -> None:
    rect = GraspRectangle(0.0, 0.0, 0.0, 20.0, 10.0)
    np.testing.assert_allclose(rect.corners(), [[-10, -5], [10, -5], [10, 5], [-10, 5]])


def test_iou_many_agrees_with_pairwise() -> None:
    rng = np.random.default_rng(7)
    truths = [GraspRectangle(*rng.uniform(40, 60, 2), rng.uniform(-2, 2), *rng.uniform(5, 30, 2)) for _ in range(20)]
    pred = GraspRectangle(50, 50, 0.3, 20, 10)
    vectorised = iou_many(pred, truths)
    pairwise = [pred.polygon().intersection(t.polygon()).area / pred.polygon().union(t.polygon()).area for t in truths]
    np.testing.assert_allclose(vectorised, pairwise, atol=1e-12)
    np.testing.assert_allclose(iou_many(pred, rectangles_to_array(truths)), vectorised)
    assert iou_many(pred, []).shape == (0,)


def test_corners_many_matches_single() -> None:
    rects = [GraspRectangle(1, 2, 0.4, 10, 3), GraspRectangle(-5, 7, -1.2, 4, 9)]
    stacked = corners_many(rectangles_to_array(rects))
    for rect, corners in zip(rects, stacked, strict=True):
        np.testing.assert_allclose(corners, rect.corners())


@pytest.mark.parametrize(
    ("kwargs", "outcome"),
    [
        pytest.param({"opening_px": 0.0}, pytest.raises(InvalidRectangleError, match="degenerate"), id="zero-open"),
        pytest.param({"jaw_px": -1.0}, pytest.raises(InvalidRectangleError, match="degenerate"), id="negative-jaw"),
        pytest.param({"x": math.inf}, pytest.raises(InvalidRectangleError, match="non-finite"), id="inf"),
        pytest.param({}, nullcontext(), id="valid"),
    ],
)
def test_rectangle_validation(kwargs: dict[str, float], outcome) -> None:
    params = {"x": 1.0, "y": 2.0, "angle": 0.1, "opening_px": 10.0, "jaw_px": 5.0} | kwargs
    with outcome:
        GraspRectangle(**params)


def test_rectangle_is_frozen() -> None:
    with pytest.raises(AttributeError):
        SQUARE.x = 3.0  # type: ignore[misc]
