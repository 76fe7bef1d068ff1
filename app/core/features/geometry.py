"""A rectangle's size: pixels always, metres when depth and intrinsics are known.

Metres assume the grasped surface is parallel to the image plane at the rectangle's depth: a pixel step along a
unit image direction (c, s) at camera z spans z·√((c/fx)² + (s/fy)²) metres. The depth is the median camera z of
the middle strip's samples (what the gripper holds), so the jaws' background does not pull it away.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from app.core.features.strips import sample_points_xy
from app.core.rgbd import CameraIntrinsics


def middle_depth_m(params: NDArray[np.float64], depth_m: NDArray[np.floating]) -> NDArray[np.float64]:
    """(n,) median camera z (metres) over each rectangle's middle-strip samples; NaN when none is valid."""
    points, strip = sample_points_xy(params)
    mid = points[:, strip == 1]
    h, w = depth_m.shape
    cols = np.rint(mid[..., 0]).astype(np.intp)
    rows = np.rint(mid[..., 1]).astype(np.intp)
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    z = np.where(inside, depth_m[np.clip(rows, 0, h - 1), np.clip(cols, 0, w - 1)], np.nan).astype(np.float64)
    # The median of each row's finite values from one sort (NaNs sort last): np.nanmedian took ~1 ms for 100 rows.
    ordered = np.sort(z, axis=1)
    count = np.isfinite(z).sum(axis=1)
    low = np.take_along_axis(ordered, np.maximum(count - 1, 0)[:, None] // 2, axis=1)[:, 0]
    high = np.take_along_axis(ordered, (count // 2)[:, None], axis=1)[:, 0]
    return np.where(count > 0, (low + high) / 2, np.nan)


def rectangle_size_m(
    params: NDArray[np.float64], depth_m: NDArray[np.floating], intrinsics: CameraIntrinsics
) -> NDArray[np.float64]:
    """(n, 2) opening and jaw length in metres of rectangles (n, 5); NaN where the middle strip has no depth."""
    p = np.asarray(params, dtype=np.float64).reshape(-1, 5)
    z = middle_depth_m(p, depth_m)
    cos_a, sin_a = np.cos(p[:, 2]), np.sin(p[:, 2])
    per_px_closing = np.hypot(cos_a / intrinsics.fx, sin_a / intrinsics.fy)
    per_px_jaw = np.hypot(sin_a / intrinsics.fx, cos_a / intrinsics.fy)
    return np.column_stack([p[:, 3] * z * per_px_closing, p[:, 4] * z * per_px_jaw])
