"""Nudging the best ranked candidates: a small local search after the forest's ranking.

The first step searches a coarse grid (centre cells, angle steps, a few openings), so the forest ranks rectangles
that may close across the object where a good grasp is, yet a little off in place, angle or size. Each of the best
``NudgeConfig.top`` candidates is moved one coordinate at a time: its centre along the closing axis by
± ``shift_along`` × its opening and across it by ± ``shift_across`` × its jaw, turned by ± ``turn_deg``, and its
opening multiplied or divided by ``opening_factor`` (jaw unchanged). The caller scores the nudges as it scores any
candidate, and a nudge replaces its parent when it scores higher (:func:`keep_better`). Rectangle parameters are
``(x_px, y_px, angle_rad, opening_px, jaw_px)``, the angle that of the closing axis in the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.core.features.maps import Region
from app.core.rectangles import corners_many, normalise_angle

NUDGES_PER_CANDIDATE = 8


@dataclass(frozen=True)
class NudgeConfig:
    """How the best candidates are nudged; ``top`` = 0 turns nudging off (the default)."""

    top: int = 0
    shift_along: float = 0.2
    shift_across: float = 0.5
    turn_deg: float = 10.0
    opening_factor: float = 1.25

    def __post_init__(self) -> None:
        if self.top < 0:
            raise ValueError(f"nudge top must be at least 0, got {self.top}")
        if self.shift_along < 0 or self.shift_across < 0 or self.turn_deg < 0:
            raise ValueError("nudge shifts and turn must not be negative")
        if self.opening_factor < 1.0:
            raise ValueError(f"nudge opening_factor must be at least 1, got {self.opening_factor}")


def nudges(
    params: NDArray[np.float64], config: NudgeConfig, openings_px: tuple[float, float]
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """The nudged rectangles (m, 5) of ``params`` (n, 5) and the row of ``params`` each came from; openings are
    clipped to ``openings_px`` (the searched range, lowest and highest), and a nudge that clipping leaves equal to
    its parent is dropped."""
    params = np.asarray(params, dtype=np.float64)
    n = params.shape[0]
    angle, opening, jaw = params[:, 2], params[:, 3], params[:, 4]
    along = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    across = np.stack([-np.sin(angle), np.cos(angle)], axis=1)
    out = np.repeat(params[:, None, :], NUDGES_PER_CANDIDATE, axis=1)  # (n, 8, 5)
    for k, sign in enumerate((1.0, -1.0)):
        out[:, k, :2] += sign * config.shift_along * opening[:, None] * along
        out[:, 2 + k, :2] += sign * config.shift_across * jaw[:, None] * across
        out[:, 4 + k, 2] = angle + sign * np.radians(config.turn_deg)
    out[:, 6, 3] = opening * config.opening_factor
    out[:, 7, 3] = opening / config.opening_factor
    low, high = openings_px
    out[:, 6:, 3] = np.clip(out[:, 6:, 3], low, high)
    parents = np.repeat(np.arange(n), NUDGES_PER_CANDIDATE)
    flat = out.reshape(-1, 5)
    changed = ~np.all(np.isclose(flat, params[parents]), axis=1)
    flat[:, 2] = normalise_angle(flat[:, 2])  # the rectangles' range: a closing axis has no direction
    return flat[changed], parents[changed]


def inside(params: NDArray[np.float64], region: Region) -> NDArray[np.bool_]:
    """Which rectangles lie wholly inside ``region`` (every corner), where their features can be computed."""
    if params.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    corners = corners_many(params)  # (n, 4, 2)
    xs, ys = corners[..., 0], corners[..., 1]
    return (
        (xs.min(axis=1) >= region.x0)
        & (xs.max(axis=1) <= region.x1 - 1)
        & (ys.min(axis=1) >= region.y0)
        & (ys.max(axis=1) <= region.y1 - 1)
    )


def keep_better(
    score: NDArray[np.float64], nudge_score: NDArray[np.float64], parents: NDArray[np.intp]
) -> dict[int, int]:
    """For each parent row, the index (into the nudges) of its best nudge when that scores strictly higher than the
    parent; parents whose nudges all score no higher are left out."""
    chosen: dict[int, int] = {}
    for parent in np.unique(parents):
        mine = np.flatnonzero(parents == parent)
        best = int(mine[np.argmax(nudge_score[mine])])
        if nudge_score[best] > score[parent]:
            chosen[int(parent)] = best
    return chosen
