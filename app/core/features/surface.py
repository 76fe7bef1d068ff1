"""Per-pixel surface normals and curvature of an organised point cloud, from box sums.

The thesis fits a surface through each point and its 50 neighbours. We take the ``WINDOW_PX``² = 7×7 = 49 pixel
neighbourhood of the organised cloud instead of a k-d tree search, so one frame costs box filters, not 300k KNN
queries. For each pixel, unnormalised box filters (OpenCV's running sums — an integral image in all but name) give
the count N of valid neighbours and the sums of x, y, z and of their six products; then

    mean = S₁ / N,   C = S₂ / N − mean·meanᵀ   (the 3×3 covariance of the neighbourhood)

and, per pixel, the smallest eigenpair of C (no ``np.linalg.eigh`` over 300k matrices; see :func:`_normals_from_sums`):

* **normal** = the eigenvector of the smallest eigenvalue λ₀, oriented towards the camera (n · p < 0);
* **curvature** (surface variation, Pauly et al. 2002) = λ₀ / (λ₀ + λ₁ + λ₂), in [0, 1/3].

Missing points (NaN) are left out of every sum; a pixel whose own point is missing, or that has fewer than
``MIN_NEIGHBOURS`` valid neighbours, gets NaN. Sums run in float64: in float32, ``S₂/N − mean²`` would cancel
catastrophically (z² ≈ 0.5 m² against variances of 1e-8 m²).

The ten planes (1, x, y, z and the six products) are box-filtered in one multi-channel OpenCV call; building them
and the per-pixel eigen step are compiled loops (:mod:`app.core.compiled`): as numpy element-plane passes they
took ~6 of the 8 ms of a 170 × 220 crop, about sixty passes over memory for a formula per pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from app.core import parallel
from app.core.compiled import jit

WINDOW_PX = 7
MIN_NEIGHBOURS = 10
#: Newton steps at most for λ₀; a simple root needs ~5, a triple one (isotropic noise, λ ≈ 1/3 each) converges
#: linearly and stops here within ~1e-9 of it.
NEWTON_STEPS = 64
#: Rows per task of the eigen step.
_BAND_ROWS = 48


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


@jit
def _moment_planes(cloud: NDArray[np.floating]) -> NDArray[np.float64]:
    """(H, W, 10) float64: validity, x, y, z, xx, xy, xz, yy, yz, zz per pixel; all zero for a missing point."""
    h, w = cloud.shape[0], cloud.shape[1]
    planes = np.zeros((h, w, 10))
    for i in range(h):
        for j in range(w):
            # np.float64, not float(): numba keeps float() of a float32 in single precision.
            x, y, z = np.float64(cloud[i, j, 0]), np.float64(cloud[i, j, 1]), np.float64(cloud[i, j, 2])
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
                continue
            planes[i, j, 0] = 1.0
            planes[i, j, 1], planes[i, j, 2], planes[i, j, 3] = x, y, z
            planes[i, j, 4], planes[i, j, 5], planes[i, j, 6] = x * x, x * y, x * z
            planes[i, j, 7], planes[i, j, 8], planes[i, j, 9] = y * y, y * z, z * z
    return planes


@jit
def _normals_from_sums(
    sums: NDArray[np.float64],
    planes: NDArray[np.float64],
    min_neighbours: float,
    normals: NDArray[np.float32],
    curvature: NDArray[np.float32],
) -> None:
    """Fill ``normals`` (H, W, 3) and ``curvature`` (H, W) from the window sums of :func:`_moment_planes`.

    The covariance is scaled to unit trace (eigenvectors and λ₀/Σλ do not change). λ₀ is the smallest root of the
    characteristic cubic; its eigenvector is orthogonal to the rows of C − λ₀I, and the longest of their three cross
    products is the best conditioned. A window of identical points has no normal
    direction: normal 0, curvature 0, as the element-plane version gave.
    """
    h, w = sums.shape[0], sums.shape[1]
    for i in range(h):
        for j in range(w):
            n = sums[i, j, 0]
            if planes[i, j, 0] == 0.0 or n < min_neighbours:
                normals[i, j, 0] = normals[i, j, 1] = normals[i, j, 2] = np.nan
                curvature[i, j] = np.nan
                continue
            mx, my, mz = sums[i, j, 1] / n, sums[i, j, 2] / n, sums[i, j, 3] / n
            a00 = sums[i, j, 4] / n - mx * mx
            a01 = sums[i, j, 5] / n - mx * my
            a02 = sums[i, j, 6] / n - mx * mz
            a11 = sums[i, j, 7] / n - my * my
            a12 = sums[i, j, 8] / n - my * mz
            a22 = sums[i, j, 9] / n - mz * mz
            trace = a00 + a11 + a22
            if not trace > 0.0:
                normals[i, j, 0] = normals[i, j, 1] = normals[i, j, 2] = 0.0
                curvature[i, j] = 0.0
                continue
            a00, a01, a02, a11, a12, a22 = a00 / trace, a01 / trace, a02 / trace, a11 / trace, a12 / trace, a22 / trace
            # λ₀ by Newton's method on det(A − λI) = c₀ − c₁λ + λ² − λ³ (trace 1) from λ = 0: left of every root
            # of a real-rooted cubic the iteration rises monotonically to the smallest, in a few steps when it is
            # simple (a surface patch); no acos / cos as in the trigonometric closed form (Smith 1961).
            c1 = a00 * a11 - a01 * a01 + a00 * a22 - a02 * a02 + a11 * a22 - a12 * a12
            c0 = a00 * (a11 * a22 - a12 * a12) - a01 * (a01 * a22 - a12 * a02) + a02 * (a01 * a12 - a11 * a02)
            smallest = 0.0
            for _ in range(NEWTON_STEPS):
                value = c0 - smallest * (c1 - smallest * (1.0 - smallest))
                slope = -c1 + smallest * (2.0 - 3.0 * smallest)
                if not value > 0.0 or not slope < 0.0:
                    break
                change = -value / slope
                smallest += change
                if change <= 1e-14 * (smallest + 1e-300):
                    break
            r00, r11, r22 = a00 - smallest, a11 - smallest, a22 - smallest
            x, y, z = a01 * a12 - a02 * r11, a02 * a01 - r00 * a12, r00 * r11 - a01 * a01  # row0 × row1
            best = x * x + y * y + z * z
            u, v, t = a01 * r22 - a02 * a12, a02 * a02 - r00 * r22, r00 * a12 - a01 * a02  # row0 × row2
            if u * u + v * v + t * t > best:
                x, y, z, best = u, v, t, u * u + v * v + t * t
            u, v, t = r11 * r22 - a12 * a12, a12 * a02 - a01 * r22, a01 * a12 - r11 * a02  # row1 × row2
            if u * u + v * v + t * t > best:
                x, y, z, best = u, v, t, u * u + v * v + t * t
            norm = math.sqrt(best)
            if norm > 0.0:
                x, y, z = x / norm, y / norm, z / norm
            if x * planes[i, j, 1] + y * planes[i, j, 2] + z * planes[i, j, 3] > 0.0:  # face the camera
                x, y, z = -x, -y, -z
            normals[i, j, 0], normals[i, j, 1], normals[i, j, 2] = x, y, z
            curvature[i, j] = max(smallest, 0.0)  # λ₀ / Σλ, Σλ = 1


def surface_maps(cloud_m: NDArray[np.floating], window_px: int = WINDOW_PX) -> SurfaceMaps:
    """Normals and curvature of an organised cloud (H, W, 3), metres, camera optical frame; NaN = missing."""
    if cloud_m.ndim != 3 or cloud_m.shape[2] != 3:
        raise ValueError(f"cloud must be H x W x 3, got shape {cloud_m.shape}")
    if window_px < 3 or window_px % 2 == 0:
        raise ValueError(f"window_px must be odd and >= 3, got {window_px}")
    planes = _moment_planes(np.ascontiguousarray(cloud_m))
    size = (window_px, window_px)
    sums = cv2.boxFilter(planes, cv2.CV_64F, size, normalize=False, borderType=cv2.BORDER_CONSTANT)
    normals = np.empty(cloud_m.shape, dtype=np.float32)
    curvature = np.empty(cloud_m.shape[:2], dtype=np.float32)
    # Bands of rows side by side (:mod:`app.core.parallel`): the eigen step is most of the surface's time.
    bands = [slice(start, start + _BAND_ROWS) for start in range(0, cloud_m.shape[0], _BAND_ROWS)]
    parallel.for_each(
        lambda k: _normals_from_sums(
            sums[bands[k]], planes[bands[k]], float(MIN_NEIGHBOURS), normals[bands[k]], curvature[bands[k]]
        ),
        len(bands),
    )
    return SurfaceMaps(normals=normals, curvature=curvature)
