"""Grasp-detection metrics: is a predicted rectangle right, given the labelled ones?

* **Rectangle metric** (Jiang et al. 2011): the closing axes differ by at most ``max_angle_deg`` and the Jaccard
  index (IoU) is at least ``min_iou``, against *any* labelled positive. The common Cornell setting is 30° / 0.25;
  the thesis (Iqbal 2014) uses a stricter 20° / 0.30.
* **Point metric**: the predicted centre lies within ``max_distance_px`` pixels of a labelled positive's centre.

Boundaries are inclusive (an angle of exactly 30° or an IoU of exactly 0.25 counts as a match).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.core.rectangles import GraspRectangle, angle_difference, iou_many, iou_pairs, rectangles_to_array


@dataclass(frozen=True, slots=True)
class RectangleMetric:
    """Angle-and-overlap criterion; see the module docstring."""

    max_angle_deg: float = 30.0
    min_iou: float = 0.25

    def __post_init__(self) -> None:
        if not 0.0 <= self.max_angle_deg <= 90.0:
            raise ValueError(f"max_angle_deg must be in [0, 90], got {self.max_angle_deg}")
        if not 0.0 < self.min_iou <= 1.0:
            raise ValueError(f"min_iou must be in (0, 1], got {self.min_iou}")

    def match_mask(self, prediction: GraspRectangle, truths: Sequence[GraspRectangle]) -> NDArray[np.bool_]:
        """For each truth, whether ``prediction`` matches it → (n,) bool."""
        if not truths:
            return np.zeros(0, dtype=bool)
        params = rectangles_to_array(truths)
        close_axis = np.degrees(angle_difference(prediction.angle, params[:, 2])) <= self.max_angle_deg
        mask = np.zeros(len(truths), dtype=bool)
        if close_axis.any():
            mask[close_axis] = iou_many(prediction, params[close_axis]) >= self.min_iou
        return mask

    def matches_any(self, prediction: GraspRectangle, truths: Sequence[GraspRectangle]) -> bool:
        """Whether ``prediction`` matches at least one truth."""
        return bool(self.match_mask(prediction, truths).any())

    def match_matrix(self, predictions: ArrayLike, truths: ArrayLike) -> NDArray[np.bool_]:
        """(n, m) whether each prediction (n, 5) matches each truth (m, 5); IoU only where the angles agree."""
        p = np.asarray(predictions, dtype=np.float64).reshape(-1, 5)
        t = np.asarray(truths, dtype=np.float64).reshape(-1, 5)
        close = np.degrees(angle_difference(p[:, None, 2], t[None, :, 2])) <= self.max_angle_deg
        mask = np.zeros(close.shape, dtype=bool)
        i, j = np.nonzero(close & self._may_reach_min_iou(p, t))
        if i.size:
            mask[i, j] = iou_pairs(p[i], t[j]) >= self.min_iou
        return mask

    def _may_reach_min_iou(self, p: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(n, m) False only where the IoU is sure to fall short of ``min_iou``, so that :meth:`match_matrix` clips
        polygons (the costly part of labelling a training's search candidates) only for the pairs that may match: pairs
        whose bounding circles lie apart (IoU 0), and pairs whose areas differ more than ``min_iou`` allows (the
        intersection is at most the smaller area and the union at least the larger, so IoU ≤ smaller / larger).
        Margins of 1e-9 keep rounding on the computed side; the matches are those of the full IoU matrix."""
        radius_p, radius_t = 0.5 * np.hypot(p[:, 3], p[:, 4]), 0.5 * np.hypot(t[:, 3], t[:, 4])
        distance = np.hypot(p[:, None, 0] - t[None, :, 0], p[:, None, 1] - t[None, :, 1])
        apart = distance > (radius_p[:, None] + radius_t[None, :]) * (1 + 1e-9) + 1e-9
        area_p, area_t = np.abs(p[:, 3] * p[:, 4]), np.abs(t[:, 3] * t[:, 4])
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.minimum(area_p[:, None], area_t[None, :]) / np.maximum(area_p[:, None], area_t[None, :])
        too_unequal = ratio < self.min_iou * (1 - 1e-9)  # NaN (two empty rectangles) is not: it is computed
        return ~apart & ~too_unequal


@dataclass(frozen=True, slots=True)
class PointMetric:
    """Centre-distance criterion; see the module docstring."""

    max_distance_px: float = 20.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_distance_px) and self.max_distance_px > 0):
            raise ValueError(f"max_distance_px must be a positive number, got {self.max_distance_px}")

    def distances_px(self, prediction: GraspRectangle, truths: Sequence[GraspRectangle]) -> NDArray[np.float64]:
        """Centre distance (pixels) from the prediction to each truth → (n,)."""
        params = rectangles_to_array(truths)
        return np.hypot(params[:, 0] - prediction.x, params[:, 1] - prediction.y)

    def matches_any(self, prediction: GraspRectangle, truths: Sequence[GraspRectangle]) -> bool:
        """Whether the prediction's centre is close enough to some truth's centre."""
        return bool((self.distances_px(prediction, truths) <= self.max_distance_px).any())


#: The standard Cornell rectangle metric (30°, IoU 0.25).
CORNELL_METRIC = RectangleMetric(30.0, 0.25)
#: The thesis's stricter rectangle metric (20°, IoU 0.30).
THESIS_METRIC = RectangleMetric(20.0, 0.30)
