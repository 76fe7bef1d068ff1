"""The depth-only half of the automatic foreground (:mod:`app.core.foreground`): what stands out of the depth, and
the support surface, found on every ``working_step``-th pixel of a frame's depth.

They need no colour, so a caller that decodes the colour image and the depth side by side (the service does) can
find them on the depth's thread while the colour image is still decoding, and hand them to
:func:`app.core.foreground.find_foreground` (:class:`DepthCues`); found there or here, the mask is the same.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from app.core.features.cloud_cues import relief_map
from app.core.rgbd import CameraIntrinsics
from app.core.support import SupportSurface, support_surface

FOREGROUND_WINDOW_PX = 101
RELIEF_THRESHOLD_M = 0.008
COARSE = 4
#: Frame pixels per working pixel at Cornell's 640 × 480, in which the foreground's windows and areas are given.
SCALE = 2
#: The masks are found every ``step`` pixels, ``step`` = the frame's longer side over this (at least 1; 2 for a
#: 640 × 480 frame, 3 for Jacquard's 1024 × 1024), with every window in those pixels: a finer camera's frame costs
#: what a coarser one's does, and its windows span the same share of the view.
WORKING_SIDE_PX = 320


def working_step(shape: tuple[int, int]) -> int:
    """Every how many frame pixels the automatic foreground samples a frame of ``shape`` (see above)."""
    return max(1, round(max(shape) / WORKING_SIDE_PX))


def every(image: NDArray, step: int) -> NDArray:
    """Every ``step``-th pixel of ``image`` in both axes, contiguous (``image[::step, ::step]``). Where ``step``
    divides both sides, OpenCV's nearest-neighbour resize picks exactly those pixels, several times faster than
    numpy's strided copy of a colour image."""
    h, w = image.shape[:2]
    if step == 1:
        return np.ascontiguousarray(image)
    if h % step or w % step:
        return np.ascontiguousarray(image[::step, ::step])
    return cv2.resize(image, (w // step, h // step), interpolation=cv2.INTER_NEAREST)


def from_depth(depth_m: NDArray[np.floating], window_px: int = FOREGROUND_WINDOW_PX) -> NDArray[np.bool_]:
    """Raw foreground from depth: relief above ``RELIEF_THRESHOLD_M`` over a ``window_px`` window."""
    return np.nan_to_num(relief_map(depth_m, window_px | 1), nan=0.0) > RELIEF_THRESHOLD_M


def local_mean(
    values: NDArray[np.float32], weight: NDArray[np.float32], window_px: int
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """The ``weight``-weighted mean of ``values`` (H, W) or (H, W, C) over a ``window_px`` box around each pixel,
    and the mean weight there. Box means of a wide window are smooth, so they are taken on a grid ``COARSE`` times
    coarser and interpolated back (a sixteenth of the work; written here because OpenCV's box filter has no
    weights and no coarse mode)."""
    h, w = weight.shape
    small = (max(1, w // COARSE), max(1, h // COARSE))
    size = (max(1, window_px // COARSE) | 1,) * 2
    # cv2.multiply: the same float32 products as numpy's broadcast, without its slow strided inner loop.
    weighted = cv2.multiply(values, cv2.merge([weight] * values.shape[2]) if values.ndim == 3 else weight)
    total = cv2.blur(cv2.resize(weight, small, interpolation=cv2.INTER_AREA), size)
    sums = cv2.blur(cv2.resize(weighted, small, interpolation=cv2.INTER_AREA), size)
    ratio = sums / (np.maximum(total, 1e-3)[..., None] if sums.ndim == 3 else np.maximum(total, 1e-3))
    mean = cv2.resize(ratio, (w, h), interpolation=cv2.INTER_LINEAR)
    return mean, cv2.resize(total, (w, h), interpolation=cv2.INTER_LINEAR)


def raised_pixels(depth_m: NDArray[np.float32], window_px: int) -> NDArray[np.bool_]:
    """Pixels more than ``RELIEF_THRESHOLD_M`` closer than the mean depth of a ``window_px`` window around them
    (:func:`from_depth`'s cue, with the window's mean from :func:`local_mean`)."""
    valid = np.isfinite(depth_m)
    z = np.where(valid, depth_m, np.float32(0.0)).astype(np.float32)
    mean, _ = local_mean(z, valid.astype(np.float32), window_px)
    return valid & (mean - z > RELIEF_THRESHOLD_M)


@dataclass(frozen=True, eq=False)
class DepthCues:
    """The depth-only cues of one frame's depth, at its working step.

    Attributes:
        depth_m: the frame's depth they were found on (H, W), NaN = missing, as :class:`RGBDFrame` holds it.
        legacy: found for the legacy foreground (relief by exact box means, no support surface) or the current one.
        raised: (h, w) bool at the working step: what stands out of its neighbourhood's depth.
        support: the support surface at the working step (``None`` for the legacy cues, or when there is none).
    """

    depth_m: NDArray[np.float32]
    legacy: bool
    raised: NDArray[np.bool_]
    support: SupportSurface | None

    def matches(self, depth_m: NDArray[np.float32], legacy: bool) -> bool:
        """Whether these are the cues of ``depth_m`` (the same values, bit for bit) for that kind of foreground."""
        if self.legacy != legacy or self.depth_m.shape != depth_m.shape or self.depth_m.dtype != depth_m.dtype:
            return False
        # As integers, so that the NaNs (one bit pattern each, from the frame's own clean-up) compare equal.
        return self.depth_m is depth_m or np.array_equal(self.depth_m.view(np.uint32), depth_m.view(np.uint32))


def small_intrinsics(intrinsics: CameraIntrinsics | None, step: int) -> CameraIntrinsics | None:
    """The same camera seen every ``step``-th pixel."""
    if intrinsics is None or step == 1:
        return intrinsics
    return CameraIntrinsics(intrinsics.fx / step, intrinsics.fy / step, intrinsics.cx / step, intrinsics.cy / step)


def depth_cues(depth_m: NDArray[np.float32], intrinsics: CameraIntrinsics | None, *, legacy: bool) -> DepthCues:
    """The depth-only cues of a frame's depth ``depth_m`` (float32 metres, NaN = missing: :attr:`RGBDFrame.depth_m`)
    seen with ``intrinsics`` (of the frame; ``None`` when unknown)."""
    step = working_step(depth_m.shape)
    small = every(depth_m, step)
    window = FOREGROUND_WINDOW_PX // SCALE
    if legacy:  # the legacy cue keeps the exact box means it was tuned with
        return DepthCues(depth_m, legacy, from_depth(small, window), None)
    # (side by side on two threads these two took longer, the GIL shared between them)
    raised = raised_pixels(small, window)
    return DepthCues(depth_m, legacy, raised, support_surface(small, small_intrinsics(intrinsics, step)))
