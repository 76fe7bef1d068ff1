"""The thesis's three point-cloud cues — depth, surface normal, curvature — as per-pixel values and bins.

* **depth** is used as *relief*: how far a pixel's surface stands out towards the camera from its neighbourhood,
  ``relief = mean z over a RELIEF_WINDOW_PX² window − z`` (metres, camera z; positive = closer than the
  surroundings). Raw camera z is useless across scenes (it only says how far the camera is), and a single support
  surface does not fit Cornell's range images (their table is sheared and shares the frame with a wall and the
  floor: a robust quadratic leaves 2.2 cm of residual on the table, as much as an object's height). A window mean
  cancels any linear trend exactly, so a tilted or sheared table gives zero relief and an object on it stands out.
  Fixed range ``RELIEF_RANGE_M`` = [−3, +6] cm, 15 bins of 6 mm.
* **normal** is the angle between the surface normal and the optical axis, radians in [0, π/2] (0 = facing the
  camera), 15 bins of 6°. The normal is the smallest-eigenvalue eigenvector of the 7×7 neighbourhood's covariance
  (:mod:`app.core.features.surface`).
* **curvature** is the surface variation λ₀ / Σλ in [0, 1/3]. It is tiny almost everywhere (Cornell: median
  0.003, 99th percentile 0.05), so it is binned on a square-root scale: ``bin = ⌊15 · √min(c / CURVATURE_MAX, 1)⌋``
  with ``CURVATURE_MAX`` = 0.1, which spreads the observed values over bins 2…11 instead of piling them into bin 0.

Missing depth propagates as NaN and then as the bin :data:`MISSING_BIN`, which histograms skip.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from app.core.features.image_filters import N_BINS
from app.core.features.surface import SurfaceMaps

CLOUD_CUES: tuple[str, ...] = ("depth", "normal", "curvature")
RELIEF_WINDOW_PX = 61
RELIEF_RANGE_M = (-0.03, 0.06)
CURVATURE_MAX = 0.1
#: Bin index of a pixel with no measurement (any channel); never a real bin.
MISSING_BIN = np.uint8(255)


@dataclass(frozen=True, eq=False)
class CloudCues:
    """Per-pixel cloud cues over a region, NaN where unknown.

    Attributes:
        relief_m: (H, W) metres towards the camera above the local mean surface (see module docstring).
        surface: normals (camera optical frame, towards the camera) and curvature; ``None`` without a point
            cloud (depth but no intrinsics), and then those two cues are missing.
        bins: (3, H, W) uint8 bin indices for ``depth, normal, curvature``; :data:`MISSING_BIN` where unknown.
    """

    relief_m: NDArray[np.float32]
    surface: SurfaceMaps | None
    bins: NDArray[np.uint8]


def relief_map(depth_m: NDArray[np.floating], window_px: int = RELIEF_WINDOW_PX) -> NDArray[np.float32]:
    """Local mean camera z minus z, metres (H, W); missing pixels are left out of the mean and stay NaN."""
    valid = np.isfinite(depth_m)
    z = np.where(valid, depth_m, 0.0).astype(np.float64)
    size = (window_px, window_px)
    sums = cv2.boxFilter(z, cv2.CV_64F, size, normalize=False, borderType=cv2.BORDER_CONSTANT)
    counts = cv2.boxFilter(valid.astype(np.float64), cv2.CV_64F, size, normalize=False, borderType=cv2.BORDER_CONSTANT)
    mean = sums / np.where(counts > 0, counts, 1.0)
    return np.where(valid, mean - z, np.nan).astype(np.float32)


def bin_values(values: NDArray[np.floating], low: float, high: float, n_bins: int = N_BINS) -> NDArray[np.uint8]:
    """Values → bins of equal width over [low, high] (values outside are clipped); NaN → :data:`MISSING_BIN`."""
    scaled = (np.asarray(values, dtype=np.float32) - np.float32(low)) * np.float32(n_bins / (high - low))
    finite = np.isfinite(scaled)
    bins = np.clip(np.where(finite, scaled, 0.0), 0, n_bins - 1).astype(np.uint8)
    bins[~finite] = MISSING_BIN
    return bins


def cloud_cues(relief_m: NDArray[np.float32], surface: SurfaceMaps | None) -> CloudCues:
    """Bin the three cues of one region: its relief map (H, W) and surface maps (or ``None`` without a cloud).

    The caller computes both over a region padded by their windows, so that a crop gives the same values as the
    whole frame (see :mod:`app.core.features.maps`). Without surface maps the normal and curvature cues are
    :data:`MISSING_BIN`.
    """
    depth_bins = bin_values(relief_m, *RELIEF_RANGE_M)
    if surface is None:
        missing = np.full(relief_m.shape, MISSING_BIN, dtype=np.uint8)
        return CloudCues(relief_m=relief_m, surface=None, bins=np.stack([depth_bins, missing, missing]))
    if surface.curvature.shape != relief_m.shape:
        raise ValueError(f"relief shape {relief_m.shape} != surface shape {surface.curvature.shape}")
    curvature_scaled = np.sqrt(np.minimum(surface.curvature / np.float32(CURVATURE_MAX), 1.0))
    bins = np.stack(
        [depth_bins, bin_values(surface.view_angle_rad, 0.0, np.pi / 2), bin_values(curvature_scaled, 0.0, 1.0)]
    )
    return CloudCues(relief_m=relief_m, surface=surface, bins=bins)
