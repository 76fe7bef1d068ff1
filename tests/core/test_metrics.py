from __future__ import annotations

import math
from contextlib import nullcontext

import numpy as np
import pytest

from app.core.metrics import CORNELL_METRIC, THESIS_METRIC, PointMetric, RectangleMetric
from app.core.rectangles import GraspRectangle, angle_difference, iou_matrix, iou_pairs, rectangles_to_array

PRED = GraspRectangle(100.0, 100.0, 0.0, 40.0, 20.0)


@pytest.mark.parametrize(
    ("truth", "cornell", "thesis"),
    [
        pytest.param(PRED, True, True, id="identical"),
        pytest.param(GraspRectangle(100, 100, math.radians(25), 40, 20), True, False, id="25-deg"),
        pytest.param(GraspRectangle(100, 100, math.radians(35), 40, 20), False, False, id="35-deg"),
        # Shifted 14 px along the 40 px axis: IoU = 26/54 ≈ 0.48 → both. 26 px: IoU = 14/66 ≈ 0.21 → neither.
        pytest.param(GraspRectangle(114, 100, 0.0, 40, 20), True, True, id="shift-14"),
        pytest.param(GraspRectangle(126, 100, 0.0, 40, 20), False, False, id="shift-26"),
        # 22 px: IoU = 18/62 ≈ 0.29 → Cornell (≥ 0.25) but not the thesis (≥ 0.30).
        pytest.param(GraspRectangle(122, 100, 0.0, 40, 20), True, False, id="shift-22"),
    ],
)
def test_rectangle_metrics(truth: GraspRectangle, cornell: bool, thesis: bool) -> None:
    assert CORNELL_METRIC.matches_any(PRED, [truth]) is cornell
    assert THESIS_METRIC.matches_any(PRED, [truth]) is thesis


def test_match_mask_against_many() -> None:
    truths = [GraspRectangle(300, 300, 0, 40, 20), PRED, GraspRectangle(100, 100, 1.2, 40, 20)]
    assert CORNELL_METRIC.match_mask(PRED, truths).tolist() == [False, True, False]
    assert CORNELL_METRIC.matches_any(PRED, truths)
    assert not CORNELL_METRIC.matches_any(PRED, [])


@pytest.mark.parametrize(
    ("truth", "threshold", "expected"),
    [
        pytest.param(GraspRectangle(110, 100, 1.0, 5, 5), 10.0, True, id="at-threshold"),
        pytest.param(GraspRectangle(110, 100.5, 1.0, 5, 5), 10.0, False, id="just-beyond"),
        pytest.param(GraspRectangle(103, 104, -1.0, 80, 5), 5.0, True, id="angle-ignored"),
    ],
)
def test_point_metric(truth: GraspRectangle, threshold: float, expected: bool) -> None:
    assert PointMetric(threshold).matches_any(PRED, [truth]) is expected


@pytest.mark.parametrize(
    ("build", "outcome"),
    [
        pytest.param(lambda: RectangleMetric(30, 0.25), nullcontext(), id="valid"),
        pytest.param(lambda: RectangleMetric(95, 0.25), pytest.raises(ValueError, match="max_angle"), id="angle"),
        pytest.param(lambda: RectangleMetric(30, 0.0), pytest.raises(ValueError, match="min_iou"), id="iou"),
        pytest.param(lambda: PointMetric(-1.0), pytest.raises(ValueError, match="positive"), id="point"),
    ],
)
def test_metric_validation(build, outcome) -> None:
    with outcome:
        build()


def test_match_matrix_agrees_with_one_by_one_matching() -> None:
    rng = np.random.default_rng(7)
    truths = [GraspRectangle(100 + 20 * k, 100.0, 0.3 * k, 40.0, 20.0) for k in range(4)]
    preds = [
        GraspRectangle(float(x), float(y), float(a), float(o), float(j))
        for x, y, a, o, j in zip(
            rng.uniform(90, 170, 40),
            rng.uniform(90, 110, 40),
            rng.uniform(-1.5, 1.5, 40),
            rng.uniform(20, 60, 40),
            rng.uniform(10, 30, 40),
            strict=True,
        )
    ]
    matrix = CORNELL_METRIC.match_matrix(rectangles_to_array(preds), rectangles_to_array(truths))
    expected = np.array([CORNELL_METRIC.match_mask(p, truths) for p in preds])
    np.testing.assert_array_equal(matrix, expected)
    assert 0 < matrix.sum() < matrix.size  # both outcomes occur
    assert CORNELL_METRIC.match_matrix(np.empty((0, 5)), rectangles_to_array(truths)).shape == (0, 4)


def test_match_matrix_equals_the_full_iou_matrix_where_it_skips_pairs() -> None:
    """The pairs the shortcut leaves unclipped (circles apart, areas too unequal) never match in the full matrix,
    down to the bounds: a rectangle 4× another's area inside it has IoU exactly 0.25."""
    rng = np.random.default_rng(11)
    n = 400
    preds = np.column_stack(
        [
            rng.uniform(0, 300, n),
            rng.uniform(0, 300, n),
            rng.uniform(-1.6, 1.6, n),
            rng.uniform(5, 120, n),
            rng.uniform(5, 60, n),
        ]
    )
    truths = np.array([[150, 150, 0.2, 40, 20], [60, 220, -0.5, 80, 30], [250, 50, 1.2, 20, 10]], dtype=np.float64)
    edge_cases = np.array(
        [
            [150, 150, 0.2, 80, 40],  # 4× the first truth's area, centred on it: IoU 0.25 exactly
            [150, 150, 0.2, 80, 40.01],  # just over 4×: IoU just under 0.25
            [150 + 30 * np.cos(0.2) + 10, 150 + 30 * np.sin(0.2), 0.2, 40, 20],  # overlapping by 10 px along the axis
            [60, 220, -0.5, 0.0, 30],  # zero area
        ]
    )
    # Two long thin rectangles end to end, 5 px overlapping: IoU 20/780, matched at min_iou 0.01 with their centres
    # 95 % of the sum of their circles' radii apart.
    truths = np.vstack([truths, [[500, 500, 0.0, 100, 4]]])
    edge_cases = np.vstack([edge_cases, [[595, 500, 0.0, 100, 4]]])
    jittered = truths[rng.integers(0, len(truths), 120)] + rng.normal(0, [6, 6, 0.3, 8, 5], (120, 5))
    preds = np.vstack([preds, jittered, edge_cases])
    thin = RectangleMetric(max_angle_deg=30.0, min_iou=0.01)
    for metric in (CORNELL_METRIC, THESIS_METRIC, RectangleMetric(max_angle_deg=90.0, min_iou=0.05), thin):
        close = np.degrees(angle_difference(preds[:, None, 2], truths[None, :, 2])) <= metric.max_angle_deg
        full = close & (iou_matrix(preds, truths) >= metric.min_iou)
        np.testing.assert_array_equal(metric.match_matrix(preds, truths), full)
        assert full.any()
    assert CORNELL_METRIC.match_matrix(edge_cases[:2], truths[:1]).ravel().tolist() == [True, False]
    assert thin.match_matrix(edge_cases[-1:], truths[-1:]).item()


def test_iou_pairs_are_the_matrix_diagonal() -> None:
    rng = np.random.default_rng(3)
    a = np.column_stack(
        [rng.uniform(0, 50, 30), rng.uniform(0, 50, 30), rng.uniform(-1, 1, 30), *rng.uniform(5, 40, (2, 30))]
    )
    b = np.column_stack(
        [rng.uniform(0, 50, 30), rng.uniform(0, 50, 30), rng.uniform(-1, 1, 30), *rng.uniform(5, 40, (2, 30))]
    )
    np.testing.assert_array_equal(iou_pairs(a, b), np.diag(iou_matrix(a, b)))
    with pytest.raises(ValueError, match="as many rectangles"):
        iou_pairs(a, b[:3])
