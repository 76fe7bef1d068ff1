"""Context features beyond the thesis (feature set ``plus-v1``): where the rectangle sits on the object.

The thesis's features describe what lies inside a rectangle; they do not say how it sits on the object as a
whole, which is what a person judging a grasp looks at first. With the foreground mask (:mod:`app.core.foreground`):

* ``ctx.fg.top`` / ``ctx.fg.mid`` / ``ctx.fg.bot`` — the share of each strip's samples on the object (a good grasp
  holds the object in its middle strip and closes its jaws from off the object);
* ``ctx.axis.cos2`` — cos 2(a − θ), with a the closing axis and θ the major axis of the object's pixels in a window
  around the rectangle (side 1.5 × its longer side), from second moments: −1 = closing across the object's length;
* ``ctx.axis.anisotropy`` — (λ₁ − λ₂) / (λ₁ + λ₂) of those moments, 0 for a round blob, → 1 for a thin bar;
* ``ctx.offset.closing`` / ``ctx.offset.jaw`` — the window's object centroid relative to the rectangle centre,
  along the closing axis / ÷ opening and across it / ÷ jaw length;
* ``ctx.fg.window`` — the share of the window on the object;
* ``geom.opening_m`` / ``geom.jaw_m`` — the rectangle's size in metres (0 when depth or intrinsics are missing).

Window sums come from integral images of the mask and its coordinate moments, so the cost per rectangle is fixed.
All values are finite; a window with no object pixels gives zeros for its moment features.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from app.core.compiled import jit
from app.core.features.geometry import rectangle_size_m
from app.core.features.maps import FrameMaps
from app.core.features.strips import StripSamples
from app.core.rgbd import RGBDFrame

CONTEXT_NAMES: tuple[str, ...] = (
    "ctx.fg.top",
    "ctx.fg.mid",
    "ctx.fg.bot",
    "ctx.axis.cos2",
    "ctx.axis.anisotropy",
    "ctx.offset.closing",
    "ctx.offset.jaw",
    "ctx.fg.window",
    "geom.opening_m",
    "geom.jaw_m",
)
WINDOW_SCALE = 1.5


@jit
def _moment_integrals(mask: NDArray[np.bool_], x0: int, y0: int) -> NDArray[np.float64]:
    """(h + 1, w + 1, 6) integral images of m, m·x, m·y, m·x², m·y², m·x·y over a mask (h, w) whose pixel (0, 0)
    is image pixel (x0, y0). One compiled pass: building the six planes and integrating them took 5 of the
    context features' 8 ms for 100 rectangles. The sums are integers, exact in float64, as cv2.integral's were."""
    h, w = mask.shape
    out = np.zeros((h + 1, w + 1, 6))
    row = np.zeros(6)
    for i in range(h):
        row[:] = 0.0
        y = float(y0 + i)
        for j in range(w):
            if mask[i, j]:
                x = float(x0 + j)
                row[0] += 1.0
                row[1] += x
                row[2] += y
                row[3] += x * x
                row[4] += y * y
                row[5] += x * y
            for k in range(6):
                out[i + 1, j + 1, k] = out[i, j + 1, k] + row[k]
    return out


def _window_moments(frame_mask: NDArray[np.bool_], params: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n, 7) sums of m, m·x, m·y, m·x², m·y², m·x·y over each rectangle's square window (image coordinates), and
    the window's area, both clipped to the frame: the whole frame's mask (H, W) is read over the box the windows
    span, so a rectangle's values are the same whatever other rectangles share its batch."""
    if params.shape[0] == 0:
        return np.zeros((0, 7))
    h, w = frame_mask.shape
    half = WINDOW_SCALE * np.maximum(params[:, 3], params[:, 4]) / 2
    left = np.clip(np.floor(params[:, 0] - half).astype(int), 0, w)
    right = np.clip(np.ceil(params[:, 0] + half).astype(int) + 1, 0, w)
    top = np.clip(np.floor(params[:, 1] - half).astype(int), 0, h)
    bottom = np.clip(np.ceil(params[:, 1] + half).astype(int) + 1, 0, h)
    x0, y0 = int(left.min()), int(top.min())
    box = np.ascontiguousarray(frame_mask[y0 : int(bottom.max()), x0 : int(right.max())])
    integral = _moment_integrals(box, x0, y0)
    left, right, top, bottom = left - x0, right - x0, top - y0, bottom - y0
    sums = integral[bottom, right] - integral[top, right] - integral[bottom, left] + integral[top, left]
    area = np.maximum((right - left) * (bottom - top), 1)
    return np.column_stack([sums, area])


def context_features(
    frame: RGBDFrame, maps: FrameMaps, params: NDArray[np.float64], samples: StripSamples
) -> NDArray[np.float32]:
    """(n, 10) context features of rectangles (n, 5); needs ``maps.foreground`` and ``maps.frame_foreground``."""
    if maps.foreground is None or maps.frame_foreground is None:
        raise ValueError("context features need the frame's foreground mask in its maps")
    n = params.shape[0]
    out = np.zeros((n, len(CONTEXT_NAMES)), dtype=np.float64)
    on_object = np.where(samples.inside, maps.foreground[samples.rows, samples.cols], False)
    for strip in range(3):
        picked = samples.strip == strip
        out[:, strip] = on_object[:, picked].mean(axis=1)
    moments = _window_moments(maps.frame_foreground, params)
    mass, sx, sy, sxx, syy, sxy, area = moments.T
    present = mass > 0
    safe = np.where(present, mass, 1.0)
    cx, cy = sx / safe, sy / safe
    cov_xx, cov_yy, cov_xy = sxx / safe - cx**2, syy / safe - cy**2, sxy / safe - cx * cy
    theta = 0.5 * np.arctan2(2 * cov_xy, cov_xx - cov_yy)
    spread = np.hypot(cov_xx - cov_yy, 2 * cov_xy)
    total = cov_xx + cov_yy
    angle = params[:, 2]
    out[:, 3] = np.where(present, np.cos(2 * (angle - theta)), 0.0)
    out[:, 4] = np.where(present & (total > 0), spread / np.where(total > 0, total, 1.0), 0.0)
    dx, dy = cx - params[:, 0], cy - params[:, 1]
    along = dx * np.cos(angle) + dy * np.sin(angle)
    across = dx * np.sin(angle) - dy * np.cos(angle)
    out[:, 5] = np.where(present, along / params[:, 3], 0.0)
    out[:, 6] = np.where(present, across / params[:, 4], 0.0)
    out[:, 7] = mass / area
    if frame.depth_m is not None and frame.intrinsics is not None:
        size_m = rectangle_size_m(params, frame.depth_m, frame.intrinsics)
        out[:, 8:10] = np.nan_to_num(size_m, nan=0.0)
    return out.astype(np.float32)
