"""The rectangle sizes the search tries, in canonical pixels: from the training labels, or from a gripper in metres.

* **Labels** (no gripper given): openings at ``opening_percentiles`` of the training positives' openings and jaws at
  ``jaw_percentiles`` of their jaws, every pair (the thesis configuration's eight sizes with the defaults of
  :func:`search_sizes`), optionally weighted so that every training image counts alike: a Jacquard view has 20–40
  times as many labels as a Cornell image, and unweighted percentiles of Cornell and Jacquard together were
  Jacquard's (openings 9–81 canonical pixels against Cornell's own 17–77). A model
  trained on canonical frames (:mod:`app.core.scale`) records canonical sizes, so these follow the object's scale.
* **Gripper** (given, and the frame has intrinsics and depth): the plate width is the jaw, and the openings run in
  ``GRIPPER_OPENINGS`` equal ratios from the larger of the gripper's narrowest opening and the labels' smallest
  searched opening up to the widest opening the gripper has, all converted to pixels at the object's depth
  (``px_per_m`` = f / z, as :func:`app.core.gripper.metres_to_px` converts). Without intrinsics a gripper cannot
  be converted, and the label sizes
  are used (the detection says so).

The object's median depth sets the searched sizes, but a rectangle's pose measures its opening at the depth of its
own middle strip (:func:`app.core.pose.grasp_pose`), which may lie farther (a grasp across a rim, over the table):
:func:`within_gripper` shortens each rectangle found with a gripper's sizes to what that gripper spans at its own
depth, so that the opening a robot is told never exceeds the gripper's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from app.core.features.geometry import rectangle_size_m
from app.core.gripper import Gripper
from app.core.rgbd import CameraIntrinsics

SizeSource = Literal["labels", "gripper"]
GRIPPER_OPENINGS = 5
#: No rectangle side below this many canonical pixels: its three strips would be a pixel or two wide.
MIN_SIDE_PX = 6.0


@dataclass(frozen=True, eq=False)
class SizePlan:
    """The (k, 2) opening × jaw sizes to search (canonical pixels) and where they came from."""

    sizes_px: NDArray[np.float64]
    source: SizeSource
    note: str | None = None

    def __post_init__(self) -> None:
        sizes = np.asarray(self.sizes_px)
        if sizes.ndim != 2 or sizes.shape[1] != 2 or sizes.shape[0] == 0 or not (sizes > 0).all():
            raise ValueError(f"sizes must be a non-empty (k, 2) array of positive pixels, got shape {sizes.shape}")

    @property
    def margin_px(self) -> int:
        """Pixels around the object that the largest rectangle centred on it may reach, plus a little."""
        return math.ceil(float(np.hypot(*self.sizes_px.max(axis=0))) / 2) + 4


def search_sizes(
    positive_sizes_px: NDArray[np.float64],
    opening_percentiles: Sequence[float] = (10, 37, 63, 90),
    jaw_percentiles: Sequence[float] = (25, 75),
    weights: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """(k, 2) opening × jaw sizes from the training positives' sizes (m, 2) (see the module docstring); with
    ``weights`` (m,) the percentiles are weighted ones (numpy's inverted-CDF method), so that, weighted by one over
    its image's count, every image counts alike however many positives it has."""
    if weights is None:
        openings = np.percentile(positive_sizes_px[:, 0], list(opening_percentiles))
        jaws = np.percentile(positive_sizes_px[:, 1], list(jaw_percentiles))
    else:
        openings = np.percentile(
            positive_sizes_px[:, 0], list(opening_percentiles), weights=weights, method="inverted_cdf"
        )
        jaws = np.percentile(positive_sizes_px[:, 1], list(jaw_percentiles), weights=weights, method="inverted_cdf")
    return np.array([[o, j] for o in openings for j in jaws])


def gripper_sizes(gripper: Gripper, px_per_m: float, smallest_opening_px: float) -> NDArray[np.float64]:
    """(k, 2) sizes for ``gripper`` at ``px_per_m`` canonical pixels per metre (see the module docstring)."""
    widest = max(gripper.max_opening_m * px_per_m, MIN_SIDE_PX)
    narrowest = min(max(gripper.min_opening_m * px_per_m, smallest_opening_px, MIN_SIDE_PX), widest)
    openings = np.geomspace(narrowest, widest, GRIPPER_OPENINGS) if widest > narrowest else np.array([widest])
    plate = max(gripper.plate_width_m * px_per_m, MIN_SIDE_PX)
    return np.column_stack([openings, np.full(openings.size, plate)])


def within_gripper(
    params: NDArray[np.float64],
    gripper: Gripper,
    depth_m: NDArray[np.floating],
    intrinsics: CameraIntrinsics,
    fallback_px: tuple[float, float],
) -> NDArray[np.float64]:
    """Rectangles (n, 5) with opening and jaw no longer than ``gripper``'s widest opening and plate at the depth
    of each one's middle strip (``depth_m`` and ``intrinsics`` of the image the rectangles are in); where a strip
    has no depth, no longer than ``fallback_px`` (opening, jaw). Twice: shortening a rectangle moves its middle
    strip."""
    limited = np.array(params, dtype=np.float64, copy=True).reshape(-1, 5)
    limits_m = np.array([gripper.max_opening_m, gripper.plate_width_m])
    for _ in range(2):
        size_m = rectangle_size_m(limited, depth_m, intrinsics)  # metres per rectangle side, NaN without depth
        metres_per_px = size_m / limited[:, 3:5]
        limit_px = np.where(np.isfinite(metres_per_px), limits_m / metres_per_px, np.asarray(fallback_px))
        limited[:, 3:5] = np.minimum(limited[:, 3:5], np.maximum(limit_px, MIN_SIDE_PX))
    return limited
