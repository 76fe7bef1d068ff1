"""Viewpoint Feature Histogram (Rusu, Bradski, Thibaux & Hsu, IROS 2010), vectorised over many point sets.

No Python library provides VFH (PCL's ``VFHEstimation`` is C++ only), so it is written here in numpy. For a set of
points pᵢ with unit normals nᵢ (camera optical frame), centroid c and mean normal n_c (normalised):

**Shape part** — the extended FPFH of the centroid against every point, as in PCL's ``computePairFeatures``.
With d = pᵢ − c and f₄ = ‖d‖, source/target are (c, n_c) → (pᵢ, nᵢ) unless |nᵢ·d| > |n_c·d|, in which case they
swap (normals exchange, d → −d) so that the source is the end whose normal is more nearly perpendicular to d.
With the source normal u, target normal n_t:

    v = (d × u) / ‖d × u‖,   w = u × v,
    θ = atan2(w · n_t, u · n_t) ∈ [−π, π]    (f₁)
    α = v · n_t ∈ [−1, 1]                     (f₂)
    φ = u · d / f₄ ∈ [−1, 1]                   (f₃; the un-swapped value, negated on a swap, as PCL does)
    f₄ = ‖pᵢ − c‖, scaled by the set's largest f₄ into [0, 1] (PCL's ``normalize_distances``: scale invariance)

each binned into ``SHAPE_BINS`` = 45 equal bins over its range. Points with d = 0 or d ∥ u have no Darboux frame
and are skipped (PCL does the same).

**Viewpoint part** — with the viewing direction ``v_p = (viewpoint − c) / ‖viewpoint − c‖``, the histogram of
``nᵢ · v_p`` ∈ [−1, 1] over ``VIEWPOINT_BINS`` = 128 bins.

Each of the five histograms is normalised to sum to 1 over the points that vote in it (PCL scales to 100), so the
descriptor has 4 × 45 + 128 = 308 values, independent of the number of points. A set with fewer than
``MIN_POINTS`` valid points gives all zeros.

The descriptor is a compiled loop per point set (:mod:`app.core.compiled`): vectorised over 100 sets × 288 samples
in numpy it was ~80 whole-array passes, 4.8 ms of the second step's 14.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from app.core.compiled import jit

SHAPE_COMPONENTS: tuple[str, ...] = ("theta", "alpha", "phi", "distance")
SHAPE_BINS = 45
VIEWPOINT_BINS = 128
VFH_LENGTH = len(SHAPE_COMPONENTS) * SHAPE_BINS + VIEWPOINT_BINS
MIN_POINTS = 3


@jit
def _bin_index(value: float, low: float, high: float, n_bins: int) -> int:
    return min(max(math.floor((value - low) * (n_bins / (high - low))), 0), n_bins - 1)


@jit
def _vfh_sets(
    points: NDArray[np.float32],
    normals: NDArray[np.float32],
    use: NDArray[np.bool_],
    viewpoint: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Descriptors (n, 308) of the sets in ``points`` / ``normals`` (n, S, 3), each over its ``use`` samples."""
    n, n_samples = use.shape
    out = np.zeros((n, VFH_LENGTH))
    theta, alpha, phi, f4 = np.empty(n_samples), np.empty(n_samples), np.empty(n_samples), np.empty(n_samples)
    votes = np.zeros(n_samples, dtype=np.bool_)
    for r in range(n):
        count = 0
        cx = cy = cz = 0.0
        mx = my = mz = 0.0
        for k in range(n_samples):
            if use[r, k]:
                count += 1
                cx += points[r, k, 0]
                cy += points[r, k, 1]
                cz += points[r, k, 2]
                mx += normals[r, k, 0]
                my += normals[r, k, 1]
                mz += normals[r, k, 2]
        if count < MIN_POINTS:
            continue
        cx, cy, cz = cx / count, cy / count, cz / count
        mean_norm = max(math.sqrt(mx * mx + my * my + mz * mz), 1e-12)
        ncx, ncy, ncz = mx / mean_norm, my / mean_norm, mz / mean_norm
        vx, vy, vz = viewpoint[0] - cx, viewpoint[1] - cy, viewpoint[2] - cz
        view_norm = max(math.sqrt(vx * vx + vy * vy + vz * vz), 1e-12)
        vx, vy, vz = vx / view_norm, vy / view_norm, vz / view_norm
        max_f4 = 0.0
        n_shape = 0
        for k in range(n_samples):
            votes[k] = False
            if not use[r, k]:
                continue
            px, py, pz = points[r, k, 0], points[r, k, 1], points[r, k, 2]
            nx, ny, nz = normals[r, k, 0], normals[r, k, 1], normals[r, k, 2]
            dx, dy, dz = px - cx, py - cy, pz - cz
            dist = math.sqrt(dx * dx + dy * dy + dz * dz)
            out[r, 4 * SHAPE_BINS + _bin_index(nx * vx + ny * vy + nz * vz, -1.0, 1.0, VIEWPOINT_BINS)] += 1.0
            if dist == 0.0:
                continue
            angle1 = (ncx * dx + ncy * dy + ncz * dz) / dist
            angle2 = (nx * dx + ny * dy + nz * dz) / dist
            if abs(angle1) < abs(angle2):  # swap source and target (see the module docstring)
                ux, uy, uz, tx, ty, tz = nx, ny, nz, ncx, ncy, ncz
                sx, sy, sz = -dx, -dy, -dz
                phi[k] = -angle2
            else:
                ux, uy, uz, tx, ty, tz = ncx, ncy, ncz, nx, ny, nz
                sx, sy, sz = dx, dy, dz
                phi[k] = angle1
            # v = d × u, w = u × v
            ax, ay, az = sy * uz - sz * uy, sz * ux - sx * uz, sx * uy - sy * ux
            v_norm = math.sqrt(ax * ax + ay * ay + az * az)
            if not v_norm > 1e-6 * dist:  # d ∥ u: no Darboux frame
                continue
            ax, ay, az = ax / v_norm, ay / v_norm, az / v_norm
            wx, wy, wz = uy * az - uz * ay, uz * ax - ux * az, ux * ay - uy * ax
            theta[k] = math.atan2(wx * tx + wy * ty + wz * tz, ux * tx + uy * ty + uz * tz)
            alpha[k] = ax * tx + ay * ty + az * tz
            f4[k] = dist
            votes[k] = True
            n_shape += 1
            max_f4 = max(max_f4, dist)
        scale = 1.0 / max_f4 if max_f4 > 0.0 else 1.0
        for k in range(n_samples):
            if votes[k]:
                out[r, _bin_index(theta[k], -math.pi, math.pi, SHAPE_BINS)] += 1.0
                out[r, SHAPE_BINS + _bin_index(alpha[k], -1.0, 1.0, SHAPE_BINS)] += 1.0
                out[r, 2 * SHAPE_BINS + _bin_index(phi[k], -1.0, 1.0, SHAPE_BINS)] += 1.0
                out[r, 3 * SHAPE_BINS + _bin_index(f4[k] * scale, 0.0, 1.0, SHAPE_BINS)] += 1.0
        if n_shape > 0:
            out[r, : 4 * SHAPE_BINS] /= n_shape
        out[r, 4 * SHAPE_BINS :] /= count
    return out


def vfh(
    points_m: NDArray[np.floating],
    normals: NDArray[np.floating],
    valid: NDArray[np.bool_] | None = None,
    viewpoint_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> NDArray[np.float64]:
    """VFH descriptors (n, 308) of n point sets: points (n, S, 3) metres and unit normals (n, S, 3), same frame.

    ``valid`` (n, S) marks the samples that belong to each set (default: those with finite point and normal).
    Component order: θ, α, φ, distance (45 bins each), then the viewpoint histogram (128).
    """
    p = np.asarray(points_m, dtype=np.float32)
    nrm = np.asarray(normals, dtype=np.float32)
    if p.ndim == 2:
        p, nrm = p[None], nrm[None]
        valid = None if valid is None else np.asarray(valid)[None]
    if p.shape != nrm.shape or p.shape[-1] != 3:
        raise ValueError(f"points {p.shape} and normals {nrm.shape} must both be (n, S, 3)")
    finite = np.isfinite(p).all(axis=-1) & np.isfinite(nrm).all(axis=-1)
    use = finite if valid is None else (np.asarray(valid, dtype=bool) & finite)
    return _vfh_sets(p, nrm, use, np.asarray(viewpoint_m, dtype=np.float64))
