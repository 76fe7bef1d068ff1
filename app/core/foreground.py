"""Where the object is: a foreground mask, from the user, a background image, the depth, or the colour.

In order of preference:

1. **user mask / ROI** — taken as given;
2. **background image** (the empty scene, as the thesis had): OpenCV's MOG2 Gaussian-mixture background model
   learns the background frame, and the frame's pixels it rejects are foreground (the thesis used a mixture with
   K = 5; MOG2 adapts the number of components per pixel up to ``nmixtures`` = 5);
3. **depth and colour** (what real users have): pixels standing more than ``RELIEF_THRESHOLD_M`` out of their
   ``FOREGROUND_WINDOW_PX``² neighbourhood's mean depth (:func:`app.core.features.cloud_cues.relief_map`; a window
   mean cancels a tilted or sheared support surface, which a single plane or quadratic does not fit on Cornell's
   range images), or more than ``COLOUR_THRESHOLD`` in colour from the local background colour (a flat object
   barely stands out of the depth);
4. **colour** alone for an RGB-only frame.

The automatic masks are found at half resolution (a mask needs no more; the window filters cost a quarter) and
cleaned the same way: an opening removes specks; components touching the image border are dropped (on Cornell
those are the wall, the floor and the table's edge, never the object) and so are those under ``MIN_AREA_PX``; the
object is the component with the best area × centrality, with the components of at least a fifth of its area near
it. An empty result raises :class:`NoObjectFound`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from app.core.features.cloud_cues import relief_map
from app.core.features.maps import Region
from app.core.rgbd import RGBDFrame
from app.errors import NoObjectFound

ForegroundSource = Literal["mask", "roi", "background", "depth+colour", "colour"]
FOREGROUND_WINDOW_PX = 101
RELIEF_THRESHOLD_M = 0.008
COLOUR_THRESHOLD = 40.0
COLOUR_WINDOW_PX = 61
MIN_AREA_PX = 150
SCALE = 2


@dataclass(frozen=True, eq=False)
class Foreground:
    """The object's pixels (H, W) bool, their bounding :class:`Region`, and how they were found; ``objects`` marks
    every object-like component (the one searched and the others), for context features."""

    mask: NDArray[np.bool_]
    region: Region
    source: ForegroundSource
    objects: NDArray[np.bool_]


def _clean(raw: NDArray[np.bool_], min_area_px: float = MIN_AREA_PX) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Opening, then (the object's components, every candidate object's components) — see the module docstring."""
    opened = cv2.morphologyEx(raw.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(opened, connectivity=8)
    if n <= 1:
        return np.zeros(raw.shape, dtype=bool), np.zeros(raw.shape, dtype=bool)
    h, w = raw.shape
    areas = stats[1:, cv2.CC_STAT_AREA].astype(np.float64)
    x0, y0 = stats[1:, cv2.CC_STAT_LEFT], stats[1:, cv2.CC_STAT_TOP]
    x1, y1 = x0 + stats[1:, cv2.CC_STAT_WIDTH], y0 + stats[1:, cv2.CC_STAT_HEIGHT]
    candidate = (areas >= min_area_px) & ~((x0 == 0) | (y0 == 0) | (x1 == w) | (y1 == h))
    if not candidate.any():
        return np.zeros(raw.shape, dtype=bool), np.zeros(raw.shape, dtype=bool)
    # The object: the component with the best area × centrality (objects are placed in view, clutter lies at
    # the edges), then the others of at least a fifth of its area near it (a handle, the far side of a cup).
    centres = centroids[1:]
    diagonal = float(np.hypot(h, w))
    off_centre = np.hypot(centres[:, 0] - (w - 1) / 2, centres[:, 1] - (h - 1) / 2) / diagonal
    merit = np.where(candidate, areas * np.exp(-((off_centre / 0.25) ** 2)), -1.0)
    best = int(np.argmax(merit))
    near = np.hypot(*(centres - centres[best]).T) <= 0.15 * diagonal + np.sqrt(areas[best])
    keep = candidate & near & (areas >= 0.2 * areas[best])
    keep[best] = True
    # Label look-up tables (row 0 = background): one gather each, where np.isin sorted the labels.
    return np.r_[False, keep][labels], np.r_[False, candidate][labels]


def from_background(frame: RGBDFrame) -> NDArray[np.bool_]:
    """Raw foreground from the frame's background image (MOG2, see the module docstring)."""
    assert frame.background_rgb is not None
    model = cv2.createBackgroundSubtractorMOG2(history=2, varThreshold=32.0, detectShadows=False)
    model.apply(frame.background_rgb, learningRate=1.0)
    return model.apply(frame.rgb, learningRate=0.0) > 0


def from_depth(depth_m: NDArray[np.floating], window_px: int = FOREGROUND_WINDOW_PX) -> NDArray[np.bool_]:
    """Raw foreground from depth: relief above ``RELIEF_THRESHOLD_M`` over a ``window_px`` window."""
    return np.nan_to_num(relief_map(depth_m, window_px | 1), nan=0.0) > RELIEF_THRESHOLD_M


def from_colour(rgb: NDArray[np.uint8], window_px: int = COLOUR_WINDOW_PX) -> NDArray[np.bool_]:
    """Raw foreground from colour: distance (RGB units, 0–441) from the local background colour, the mean over a
    ``window_px`` window (a median is more robust to the object's own pixels but cost 4× as much, for one more
    Cornell image of 70 with all its grasps inside the foreground box)."""
    background = cv2.blur(rgb, (window_px | 1, window_px | 1))
    difference = cv2.absdiff(rgb, background).astype(np.float32)
    # Squared distance summed over the channels by cv2.transform: numpy's sum over the last axis was 3× slower.
    squared = cv2.transform(difference * difference, np.ones((1, 3), np.float32))
    return squared > COLOUR_THRESHOLD**2


def _automatic(frame: RGBDFrame) -> tuple[NDArray[np.bool_], NDArray[np.bool_], ForegroundSource]:
    """Background, depth + colour or colour foreground at 1/``SCALE`` resolution, scaled back nearest-neighbour."""
    h, w = frame.shape
    small_rgb = np.ascontiguousarray(frame.rgb[::SCALE, ::SCALE])
    source: ForegroundSource
    if frame.background_rgb is not None:
        raw = from_background(frame)[::SCALE, ::SCALE]
        source = "background"
    elif frame.depth_m is not None:
        # Either cue: a flat object (glasses, a pen) barely stands out of the depth but does of the table's colour.
        small_depth = np.ascontiguousarray(frame.depth_m[::SCALE, ::SCALE])
        raw = from_depth(small_depth, FOREGROUND_WINDOW_PX // SCALE) | from_colour(small_rgb, COLOUR_WINDOW_PX // SCALE)
        source = "depth+colour"
    else:
        raw, source = from_colour(small_rgb, COLOUR_WINDOW_PX // SCALE), "colour"
    small, small_all = _clean(raw, min_area_px=MIN_AREA_PX / SCALE**2)
    # 0/1 bytes scaled nearest-neighbour stay 0/1, so the result may be viewed as bool without a comparison.
    full = cv2.resize(small.view(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).view(bool)
    full_all = cv2.resize(small_all.view(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).view(bool)
    return full, full_all, source


def find_foreground(
    frame: RGBDFrame,
    *,
    mask: NDArray[np.bool_] | None = None,
    roi: Region | None = None,
    margin_px: int = 0,
) -> Foreground:
    """The object's pixels by the first source available (see the module docstring); ``margin_px`` grows the
    bounding region. Raises :class:`NoObjectFound` when nothing is left."""
    source: ForegroundSource
    objects = None
    if mask is not None:
        if mask.shape != frame.shape:
            raise ValueError(f"mask shape {mask.shape} != frame shape {frame.shape}")
        found, source = np.ascontiguousarray(mask, dtype=bool), "mask"
    elif roi is not None:
        found = np.zeros(frame.shape, dtype=bool)
        found[roi.y0 : roi.y1, roi.x0 : roi.x1] = True
        source = "roi"
    else:
        found, objects, source = _automatic(frame)
    x, y, width, height = cv2.boundingRect(found.view(np.uint8))  # of the non-zero pixels; 0 × 0 when none
    if width == 0:
        raise NoObjectFound(f"no object found in the frame (foreground from {source} is empty)")
    corners = np.array([[x, y], [x + width - 1, y + height - 1]])
    region = Region.around(corners, frame.shape, margin_px=margin_px)
    return Foreground(mask=found, region=region, source=source, objects=found if objects is None else objects)
