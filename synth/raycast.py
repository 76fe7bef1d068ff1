"""Lines against triangle meshes, vectorised (Möller & Trumbore 1997), numpy only.

A line is ``origin + t · direction`` for every real t (both ways); points and directions share the meshes' frame and
unit (the labeller's: world, metres). Work is split into chunks of rays so that no temporary holds more than
``MAX_PAIRS`` ray–triangle pairs (~8 MB per float64 temporary at the default).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from numpy.typing import NDArray

MAX_PAIRS = 1_000_000
_PARALLEL = 1e-12  # |det| below this: the line lies in the triangle's plane (no crossing point)


def _chunks(count: int, faces: int) -> Iterator[slice]:
    step = max(1, MAX_PAIRS // max(faces, 1))
    for start in range(0, count, step):
        yield slice(start, min(count, start + step))


def _crossings(
    origins: NDArray[np.float64], directions: NDArray[np.float64], triangles: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(r, f) line parameter of each line's crossing with each triangle, NaN where it misses.

    Möller–Trumbore's determinants with the scalar triple products regrouped so that each is one matrix product of
    a per-line and a per-triangle term: with e₁, e₂ the edges from v₀, n = e₁ × e₂ and the line's moment m = o × d,
    det = −d·n, u·det = m·e₂ − d·(e₂ × v₀), v·det = −m·e₁ − d·(v₀ × e₁), t·det = o·n − v₀·n."""
    v0 = triangles[:, 0]
    e1 = triangles[:, 1] - v0
    e2 = triangles[:, 2] - v0
    n = np.cross(e1, e2)
    moment = np.cross(origins, directions)
    det = -(directions @ n.T)
    ok = np.abs(det) > _PARALLEL
    inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
    u = (moment @ e2.T - directions @ np.cross(e2, v0).T) * inv
    v = (-(moment @ e1.T) - directions @ np.cross(v0, e1).T) * inv
    t = (origins @ n.T - np.einsum("fk,fk->f", v0, n)) * inv
    hit = ok & (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0)
    return np.where(hit, t, np.nan)


def line_extremes(
    origins: NDArray[np.float64], directions: NDArray[np.float64], triangles: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
    """For each line (r, 3) the first and last crossing with the mesh ``triangles`` (f, 3, 3): ``t_min, face_min,
    t_max, face_max`` (r,) each; NaN and -1 where the line misses it. Of a closed mesh, these are where two jaws
    closing along the line from either side would first touch it."""
    count = len(origins)
    t_min = np.full(count, np.nan)
    t_max = np.full(count, np.nan)
    face_min = np.full(count, -1, dtype=np.int64)
    face_max = np.full(count, -1, dtype=np.int64)
    for part in _chunks(count, len(triangles)):
        t = _crossings(origins[part], directions[part], triangles)
        any_hit = np.isfinite(t).any(axis=1)
        if not any_hit.any():
            continue
        low = np.where(np.isnan(t), np.inf, t)
        high = np.where(np.isnan(t), -np.inf, t)
        arg_low, arg_high = low.argmin(axis=1), high.argmax(axis=1)
        rows = np.arange(len(t))
        t_min[part] = np.where(any_hit, low[rows, arg_low], np.nan)
        t_max[part] = np.where(any_hit, high[rows, arg_high], np.nan)
        face_min[part] = np.where(any_hit, arg_low, -1)
        face_max[part] = np.where(any_hit, arg_high, -1)
    return t_min, face_min, t_max, face_max


def segments_blocked(
    starts: NDArray[np.float64], ends: NDArray[np.float64], triangles: NDArray[np.float64], margin: float = 1e-4
) -> NDArray[np.bool_]:
    """(r,) whether the segment from each start to its end (r, 3) crosses the mesh ``triangles`` (f, 3, 3) more
    than ``margin`` (the segment's unit) from both ends."""
    blocked = np.zeros(len(starts), dtype=bool)
    if not len(triangles):
        return blocked
    directions = ends - starts
    length = np.linalg.norm(directions, axis=1)
    for part in _chunks(len(starts), len(triangles)):
        t = _crossings(starts[part], directions[part], triangles)
        lo = (margin / np.maximum(length[part], 1e-12))[:, None]
        with np.errstate(invalid="ignore"):
            blocked[part] = ((t > lo) & (t < 1.0 - lo)).any(axis=1)
    return blocked
