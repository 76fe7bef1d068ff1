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
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

SHAPE_COMPONENTS: tuple[str, ...] = ("theta", "alpha", "phi", "distance")
SHAPE_BINS = 45
VIEWPOINT_BINS = 128
VFH_LENGTH = len(SHAPE_COMPONENTS) * SHAPE_BINS + VIEWPOINT_BINS
MIN_POINTS = 3


Vec = tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]


def _dot(a: Vec, b: Vec) -> NDArray[np.float32]:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _select(mask: NDArray[np.bool_], a: Vec, b: Vec) -> Vec:
    return (np.where(mask, a[0], b[0]), np.where(mask, a[1], b[1]), np.where(mask, a[2], b[2]))


def _planes(values: NDArray[np.float32]) -> Vec:
    """(…, 3) → three contiguous (…) component planes: strided ``[..., k]`` reads were the descriptor's main cost."""
    x, y, z = np.moveaxis(values, -1, 0).copy()
    return x, y, z


def _bin(values: NDArray[np.floating], low: float, high: float, n_bins: int) -> NDArray[np.intp]:
    return np.clip(np.floor((values - low) * (n_bins / (high - low))), 0, n_bins - 1).astype(np.intp)


def _histograms(bins: NDArray[np.intp], votes: NDArray[np.bool_], n_bins: int) -> NDArray[np.float64]:
    """Per-set normalised histograms (n, n_bins) of bin indices (n, S) where ``votes``."""
    n = bins.shape[0]
    key = (np.arange(n)[:, None] * n_bins + bins)[votes]
    counts = np.bincount(key, minlength=n * n_bins).reshape(n, n_bins).astype(np.float64)
    totals = counts.sum(axis=1, keepdims=True)
    return counts / np.where(totals > 0, totals, 1.0)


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
    # float32 throughout: the pair features are angles of unit vectors, and float32 halves the memory traffic.
    p = np.asarray(points_m, dtype=np.float32)
    nrm = np.asarray(normals, dtype=np.float32)
    if p.ndim == 2:
        p, nrm = p[None], nrm[None]
        valid = None if valid is None else np.asarray(valid)[None]
    if p.shape != nrm.shape or p.shape[-1] != 3:
        raise ValueError(f"points {p.shape} and normals {nrm.shape} must both be (n, S, 3)")
    finite = np.isfinite(p).all(axis=-1) & np.isfinite(nrm).all(axis=-1)
    use = finite if valid is None else (np.asarray(valid, dtype=bool) & finite)
    count = use.sum(axis=1)
    enough = count >= MIN_POINTS
    use &= enough[:, None]
    zero = np.float32(0.0)
    p = _planes(np.where(use[..., None], p, zero))
    nrm = _planes(np.where(use[..., None], nrm, zero))
    safe_count = np.maximum(count, 1).astype(np.float32)
    centroid = tuple((c.sum(axis=1, dtype=np.float64) / safe_count).astype(np.float32)[:, None] for c in p)
    mean = tuple(c.sum(axis=1)[:, None] for c in nrm)
    mean_norm = np.maximum(np.sqrt(_dot(mean, mean)), np.float32(1e-12))  # type: ignore[arg-type]
    n_c = tuple(np.broadcast_to(c / mean_norm, p[0].shape) for c in mean)

    d = (p[0] - centroid[0], p[1] - centroid[1], p[2] - centroid[2])
    f4 = np.sqrt(_dot(d, d))
    safe_f4 = np.where(f4 > 0, f4, np.float32(1.0))
    angle1 = _dot(n_c, d) / safe_f4  # type: ignore[arg-type]
    angle2 = _dot(nrm, d) / safe_f4
    swap = np.abs(angle1) < np.abs(angle2)
    u = _select(swap, nrm, n_c)  # type: ignore[arg-type]
    target = _select(swap, n_c, nrm)  # type: ignore[arg-type]
    d_src = _select(swap, (-d[0], -d[1], -d[2]), d)
    phi = np.where(swap, -angle2, angle1)
    v = _cross(d_src, u)
    v_norm = np.sqrt(_dot(v, v))
    # d ∥ u leaves no Darboux frame; the threshold is relative to f₄ (|d × u| = f₄ sin∠(d, u)).
    has_frame = v_norm > np.float32(1e-6) * f4
    shape_votes = use & (f4 > 0) & has_frame
    inv_v = 1.0 / np.where(has_frame, v_norm, np.float32(1.0))
    v = (v[0] * inv_v, v[1] * inv_v, v[2] * inv_v)
    w = _cross(u, v)
    theta = np.arctan2(_dot(w, target), _dot(u, target))
    alpha = _dot(v, target)
    max_f4 = np.where(shape_votes, f4, zero).max(axis=1, keepdims=True)
    distance = f4 / np.where(max_f4 > 0, max_f4, np.float32(1.0))

    view = tuple(np.float32(vp) - c for vp, c in zip(viewpoint_m, centroid, strict=True))
    view_norm = np.maximum(np.sqrt(_dot(view, view)), np.float32(1e-12))  # type: ignore[arg-type]
    cos_view = _dot(nrm, tuple(c / view_norm for c in view))  # type: ignore[arg-type]

    parts = [
        _histograms(_bin(theta, -np.pi, np.pi, SHAPE_BINS), shape_votes, SHAPE_BINS),
        _histograms(_bin(alpha, -1.0, 1.0, SHAPE_BINS), shape_votes, SHAPE_BINS),
        _histograms(_bin(phi, -1.0, 1.0, SHAPE_BINS), shape_votes, SHAPE_BINS),
        _histograms(_bin(distance, 0.0, 1.0, SHAPE_BINS), shape_votes, SHAPE_BINS),
        _histograms(_bin(cos_view, -1.0, 1.0, VIEWPOINT_BINS), use, VIEWPOINT_BINS),
    ]
    return np.concatenate(parts, axis=1)
