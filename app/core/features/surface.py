"""Per-pixel surface normals and curvature of an organised point cloud, from box sums.

The thesis fits a surface through each point and its 50 neighbours. We take the ``WINDOW_PX``² = 7×7 = 49 pixel
neighbourhood of the organised cloud instead of a k-d tree search, so one frame costs box filters, not 300k KNN
queries. For each pixel, unnormalised box filters (OpenCV's running sums — an integral image in all but name) give
the count N of valid neighbours and the sums of x, y, z and of their six products; then

    mean = S₁ / N,   C = S₂ / N − mean·meanᵀ   (the 3×3 covariance of the neighbourhood)

and, per pixel, a closed-form symmetric 3×3 eigen-decomposition (no ``np.linalg.eigh`` over 300k matrices):

* **normal** = the eigenvector of the smallest eigenvalue λ₀, oriented towards the camera (n · p < 0);
* **curvature** (surface variation, Pauly et al. 2002) = λ₀ / (λ₀ + λ₁ + λ₂), in [0, 1/3].

Missing points (NaN) are left out of every sum; a pixel whose own point is missing, or that has fewer than
``MIN_NEIGHBOURS`` valid neighbours, gets NaN. Sums run in float64: in float32, ``S₂/N − mean²`` would cancel
catastrophically (z² ≈ 0.5 m² against variances of 1e-8 m²).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

WINDOW_PX = 7
MIN_NEIGHBOURS = 10


@dataclass(frozen=True, eq=False)
class SurfaceMaps:
    """Per-pixel surface estimates, NaN where unknown.

    Attributes:
        normals: (H, W, 3) unit normals in the camera optical frame, pointing towards the camera.
        curvature: (H, W) surface variation λ₀ / Σλ in [0, 1/3].
    """

    normals: NDArray[np.float32]
    curvature: NDArray[np.float32]

    @property
    def view_angle_rad(self) -> NDArray[np.float32]:
        """(H, W) angle between each normal and the optical axis (facing the camera = 0), radians in [0, π/2]."""
        return np.arccos(np.clip(-self.normals[..., 2], 0.0, 1.0)).astype(np.float32)


def _box_sum(values: NDArray[np.float64], window_px: int) -> NDArray[np.float64]:
    return cv2.boxFilter(values, cv2.CV_64F, (window_px, window_px), normalize=False, borderType=cv2.BORDER_CONSTANT)


def _smallest_eigenpairs(
    a00: NDArray[np.floating],
    a11: NDArray[np.floating],
    a22: NDArray[np.floating],
    a01: NDArray[np.floating],
    a02: NDArray[np.floating],
    a12: NDArray[np.floating],
) -> tuple[NDArray[np.floating], NDArray[np.floating], NDArray[np.floating]]:
    """Closed-form eigen-solution of symmetric 3×3 matrices given as six element arrays (any equal shapes).

    Returns the smallest eigenvalue λ₀, the eigenvalue sum λ₀ + λ₁ + λ₂ (the trace) and λ₀'s unit eigenvector
    stacked on the last axis. λ₀ comes from the trigonometric solution of the characteristic cubic (Smith 1961).
    Element planes instead of an (…, 3, 3) array: the stacked version spent most of its time in ``np.cross``,
    ``np.stack`` and ``take_along_axis`` (profiled: 15 of 22 ms on a 200×200 crop).
    """
    q = (a00 + a11 + a22) / 3.0
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    d0, d1, d2 = a00 - q, a11 - q, a22 - q
    p = np.sqrt(np.maximum(d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * p1, 0.0) / 6.0)
    inv_p = 1.0 / np.where(p > 0, p, 1.0)
    b00, b11, b22, b01, b02, b12 = d0 * inv_p, d1 * inv_p, d2 * inv_p, a01 * inv_p, a02 * inv_p, a12 * inv_p
    det_b = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    phi = np.arccos(np.clip(det_b / 2.0, -1.0, 1.0)) / 3.0
    smallest = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    # λ₀'s eigenvector is orthogonal to the rows of (C − λ₀ I); the longest of their three cross products is the
    # best conditioned.
    r00, r11, r22 = a00 - smallest, a11 - smallest, a22 - smallest
    c01 = (a01 * a12 - a02 * r11, a02 * a01 - r00 * a12, r00 * r11 - a01 * a01)  # row0 × row1
    c02 = (a01 * r22 - a02 * a12, a02 * a02 - r00 * r22, r00 * a12 - a01 * a02)  # row0 × row2
    c12 = (r11 * r22 - a12 * a12, a12 * a02 - a01 * r22, a01 * a12 - r11 * a02)  # row1 × row2
    n01 = c01[0] ** 2 + c01[1] ** 2 + c01[2] ** 2
    n02 = c02[0] ** 2 + c02[1] ** 2 + c02[2] ** 2
    n12 = c12[0] ** 2 + c12[1] ** 2 + c12[2] ** 2
    use02 = n02 > n01
    best = [np.where(use02, u, v) for u, v in zip(c02, c01, strict=True)]
    best_norm = np.where(use02, n02, n01)
    use12 = n12 > best_norm
    best = [np.where(use12, u, v) for u, v in zip(c12, best, strict=True)]
    best_norm = np.sqrt(np.where(use12, n12, best_norm))
    vector = np.stack(best, axis=-1) / np.where(best_norm > 0, best_norm, 1.0)[..., None]
    return smallest, 3.0 * q, vector


def surface_maps(cloud_m: NDArray[np.floating], window_px: int = WINDOW_PX) -> SurfaceMaps:
    """Normals and curvature of an organised cloud (H, W, 3), metres, camera optical frame; NaN = missing."""
    if cloud_m.ndim != 3 or cloud_m.shape[2] != 3:
        raise ValueError(f"cloud must be H x W x 3, got shape {cloud_m.shape}")
    if window_px < 3 or window_px % 2 == 0:
        raise ValueError(f"window_px must be odd and >= 3, got {window_px}")
    valid = np.isfinite(cloud_m).all(axis=2)
    points = np.where(valid[..., None], cloud_m, 0.0).astype(np.float64)
    count = _box_sum(valid.astype(np.float64), window_px)
    enough = valid & (count >= MIN_NEIGHBOURS)
    n = np.where(enough, count, 1.0)
    mean = np.stack([_box_sum(points[..., i], window_px) for i in range(3)], axis=-1) / n[..., None]
    cov = {
        f"{i}{j}": _box_sum(points[..., i] * points[..., j], window_px) / n - mean[..., i] * mean[..., j]
        for i in range(3)
        for j in range(i, 3)
    }
    # Scale each matrix to unit trace (eigenvectors and λ₀/Σλ do not change), which makes float32 enough for the
    # eigen step: it is then the cancellation-free part, and half the cost in float32.
    trace = cov["00"] + cov["11"] + cov["22"]
    inv_trace = 1.0 / np.where(trace > 0, trace, 1.0)
    elements = (cov[k] * inv_trace for k in ("00", "11", "22", "01", "02", "12"))
    smallest, total, normal = _smallest_eigenpairs(*(e.astype(np.float32) for e in elements))
    curvature = np.where((trace > 0) & (total > 0), np.maximum(smallest, 0.0) / np.where(total > 0, total, 1.0), 0.0)
    facing_away = (normal * cloud_m).sum(axis=-1) > 0
    normal[facing_away] *= -1.0
    normal[~enough] = np.nan
    curvature[~enough] = np.nan
    return SurfaceMaps(normals=normal.astype(np.float32, copy=False), curvature=curvature.astype(np.float32))
