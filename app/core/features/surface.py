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


def _smallest_eigenpairs(cov: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Eigenvalues (..., 3) ascending and the smallest eigenvalue's unit eigenvector (..., 3) of symmetric 3×3
    matrices, in closed form (Smith 1961: the trigonometric solution of the characteristic cubic)."""
    a00, a11, a22 = cov[..., 0, 0], cov[..., 1, 1], cov[..., 2, 2]
    a01, a02, a12 = cov[..., 0, 1], cov[..., 0, 2], cov[..., 1, 2]
    q = (a00 + a11 + a22) / 3.0
    p1 = a01**2 + a02**2 + a12**2
    p2 = (a00 - q) ** 2 + (a11 - q) ** 2 + (a22 - q) ** 2 + 2.0 * p1
    p = np.sqrt(np.maximum(p2, 0.0) / 6.0)
    safe_p = np.where(p > 0, p, 1.0)
    b00, b11, b22 = (a00 - q) / safe_p, (a11 - q) / safe_p, (a22 - q) / safe_p
    b01, b02, b12 = a01 / safe_p, a02 / safe_p, a12 / safe_p
    det_b = b00 * (b11 * b22 - b12**2) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    phi = np.arccos(np.clip(det_b / 2.0, -1.0, 1.0)) / 3.0
    largest = q + 2.0 * p * np.cos(phi)
    smallest = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    middle = 3.0 * q - largest - smallest
    eigenvalues = np.stack([smallest, middle, largest], axis=-1)
    # The eigenvector of λ₀ is orthogonal to the rows of (C − λ₀ I): take the largest cross product of two rows.
    shifted = cov - smallest[..., None, None] * np.eye(3)
    r0, r1, r2 = shifted[..., 0, :], shifted[..., 1, :], shifted[..., 2, :]
    crosses = np.stack([np.cross(r0, r1), np.cross(r0, r2), np.cross(r1, r2)], axis=-2)
    norms = np.linalg.norm(crosses, axis=-1)
    best = np.argmax(norms, axis=-1)
    vector = np.take_along_axis(crosses, best[..., None, None], axis=-2)[..., 0, :]
    length = np.take_along_axis(norms, best[..., None], axis=-1)
    vector = vector / np.where(length > 0, length, 1.0)
    return eigenvalues, vector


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
    cov = np.empty((*points.shape[:2], 3, 3))
    for i in range(3):
        for j in range(i, 3):
            second = _box_sum(points[..., i] * points[..., j], window_px) / n
            cov[..., i, j] = cov[..., j, i] = second - mean[..., i] * mean[..., j]
    eigenvalues, normal = _smallest_eigenpairs(cov)
    eigenvalues = np.maximum(eigenvalues, 0.0)
    total = eigenvalues.sum(axis=-1)
    curvature = np.where(total > 0, eigenvalues[..., 0] / np.where(total > 0, total, 1.0), 0.0)
    facing_away = (normal * points).sum(axis=-1) > 0
    normal[facing_away] *= -1.0
    normal[~enough] = np.nan
    curvature[~enough] = np.nan
    return SurfaceMaps(normals=normal.astype(np.float32), curvature=curvature.astype(np.float32))
