"""How big the object is in pixels, and the factor that brings a frame to the detector's canonical scale.

The features (3×3 and 5×5 filters, the relief window, the surface window, the rectangles' pixel sizes) and the
search grid are pixel-scale quantities; a model trained on Cornell's Kinect at ~1 m sees objects 10–100 px across,
and a 1024² Jacquard render or a closer camera shows them several times larger. Rather than make every feature
scale-free, each frame is resampled (:mod:`app.core.canonical`) by a factor ``s`` so that its object appears at the
scale the model was trained at, and training frames go through the same resampling.

The factor comes from (``ScaleConfig.mode``):

* ``extent`` — the object's own extent: its **mean chord**, the length of the object's run through an object pixel
  along a direction, averaged over the object's pixels and over directions every ``CHORD_STEP_DEG`` (for a disc of
  diameter d it is 8d/(3π) ≈ 0.85·d; an elongated object's lies between its width and its length).
  ``s = target_chord_px / mean chord``. Needs nothing but the foreground, so it works without intrinsics;
* ``metric`` — the camera: ``s = target_px_per_m / (f / z)``, f the focal length in pixels and z the object's
  median camera depth; falls back to ``extent`` when the frame lacks intrinsics or depth;
* ``none`` — s = 1 (the thesis's configuration: every size a fixed pixel size).

The default is ``metric`` with ``extent`` as its fallback, at Cornell's scale: ``target_px_per_m`` = 525 is the
Kinect's focal length over Cornell's ~1 m depth (so Cornell frames stay as they are), and ``target_chord_px`` = 40
is the scale objects seen without intrinsics are brought to. Why (``reports/studies/README.md``): ``extent`` on
every frame made Cornell's object-wise CV worse than Cornell at its own scale, while Cornell-trained models found
far more right grasps on the Jacquard views with ``extent`` than at their own scale, most at 40 px among 40, 50, 60
and 72. That choice was made on those Jacquard development views, so the Cornell → Jacquard figure it gives is
optimistic by however much it fitted them; the locked-away Jacquard object is the honest check.


``s`` is clipped to [``min_factor``, ``max_factor``], and lowered so that the object's bounding box stays within
``max_box_px`` canonical pixels (so a large object in a large frame stays fast); a factor within ``snap`` of 1 is
taken as 1, so a frame already at the model's scale is used as it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from app.core.rgbd import RGBDFrame

ScaleMode = Literal["extent", "metric", "none"]
ScaleSource = Literal["extent", "metric", "none"]
CHORD_STEP_DEG = 30
#: Chords are measured on a mask at most this many pixels on its longer side (the statistic needs no more).
CHORD_MAX_SIDE_PX = 160


@dataclass(frozen=True)
class ScaleConfig:
    """How frames are brought to the canonical scale (see the module docstring)."""

    mode: ScaleMode = "metric"
    target_chord_px: float = 40.0
    target_px_per_m: float = 525.0
    min_factor: float = 0.15
    max_factor: float = 3.0
    max_box_px: float = 300.0**2
    snap: float = 0.1

    def __post_init__(self) -> None:
        if self.mode not in ("extent", "metric", "none"):
            raise ValueError(f"scale mode must be extent, metric or none, got {self.mode!r}")
        if not (0 < self.min_factor <= 1 <= self.max_factor < math.inf):
            raise ValueError(f"need 0 < min_factor <= 1 <= max_factor, got {self.min_factor}, {self.max_factor}")
        positive = (self.target_chord_px, self.target_px_per_m, self.max_box_px)
        if not all(0 < v < math.inf for v in positive) or not 0 <= self.snap < 1:
            raise ValueError("target_chord_px, target_px_per_m and max_box_px must be positive, snap in [0, 1)")


@dataclass(frozen=True)
class ScaleEstimate:
    """The factor (canonical pixels per frame pixel), where it came from, and what it was computed from."""

    factor: float
    source: ScaleSource
    mean_chord_px: float
    object_depth_m: float | None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.factor) and self.factor > 0):
            raise ValueError(f"scale factor must be positive and finite, got {self.factor}")


def _runs_sum(mask: NDArray[np.uint8]) -> tuple[float, float]:
    """(Σ r², Σ r) over the vertical runs of a 0/1 mask (one run: consecutive ones in a column)."""
    # Columns made rows: the starts and ends of runs then come out of np.nonzero in the same (column, row) order,
    # and pair up without sorting.
    padded = np.zeros((mask.shape[1], mask.shape[0] + 2), np.int8)
    padded[:, 1:-1] = mask.T
    steps = np.diff(padded, axis=1)
    starts = np.flatnonzero(steps == 1)
    ends = np.flatnonzero(steps == -1)
    lengths = (ends - starts).astype(np.float64)  # a run never crosses a row of ``steps``: same row, so same offset
    return float((lengths**2).sum()), float(lengths.sum())


def mean_chord_px(mask: NDArray[np.bool_]) -> float:
    """The object's mean chord in pixels (see the module docstring); 0 for an empty mask. Measured on the mask's
    bounding box, shrunk to at most ``CHORD_MAX_SIDE_PX`` on its longer side, at every ``CHORD_STEP_DEG``."""
    x, y, w, h = cv2.boundingRect(mask.view(np.uint8))
    if w == 0:
        return 0.0
    box = mask[y : y + h, x : x + w].view(np.uint8)
    shrink = min(1.0, CHORD_MAX_SIDE_PX / max(w, h))
    if shrink < 1.0:
        box = cv2.resize(box, (max(1, round(w * shrink)), max(1, round(h * shrink))), interpolation=cv2.INTER_NEAREST)
    side = math.ceil(math.hypot(*box.shape)) + 2
    canvas = np.zeros((side, side), np.uint8)
    top, left = (side - box.shape[0]) // 2, (side - box.shape[1]) // 2
    canvas[top : top + box.shape[0], left : left + box.shape[1]] = box
    squares = lengths = 0.0
    for angle in range(0, 180, CHORD_STEP_DEG):
        turn = cv2.getRotationMatrix2D((side / 2 - 0.5, side / 2 - 0.5), float(angle), 1.0)
        turned = cv2.warpAffine(canvas, turn, (side, side), flags=cv2.INTER_NEAREST) if angle else canvas
        s2, s1 = _runs_sum(turned)
        squares, lengths = squares + s2, lengths + s1
    return squares / lengths / shrink if lengths > 0 else 0.0


def object_depth_m(frame: RGBDFrame, mask: NDArray[np.bool_]) -> float | None:
    """The median camera z (metres) of the object's pixels with depth, ``None`` without any."""
    if frame.depth_m is None:
        return None
    values = frame.depth_m[mask]
    values = values[np.isfinite(values)]
    return float(np.median(values)) if values.size else None


def estimate_scale(frame: RGBDFrame, mask: NDArray[np.bool_], config: ScaleConfig) -> ScaleEstimate:
    """The canonical-scale factor of ``frame`` whose object is ``mask`` (see the module docstring)."""
    chord = mean_chord_px(mask)
    depth = object_depth_m(frame, mask)
    if config.mode == "none" or chord <= 0:
        return ScaleEstimate(1.0, "none", chord, depth)
    source: ScaleSource
    if config.mode == "metric" and frame.intrinsics is not None and depth is not None:
        focal = math.sqrt(frame.intrinsics.fx * frame.intrinsics.fy)
        factor, source = config.target_px_per_m / (focal / depth), "metric"
    else:
        factor, source = config.target_chord_px / chord, "extent"
    _, _, w, h = cv2.boundingRect(mask.view(np.uint8))
    factor = min(max(factor, config.min_factor), config.max_factor, math.sqrt(config.max_box_px / max(w * h, 1)))
    if abs(factor - 1.0) <= config.snap:
        factor = 1.0
    return ScaleEstimate(float(factor), source, chord, depth)
