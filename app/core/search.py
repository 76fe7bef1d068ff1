"""The search's first step: score every rectangle on a grid of centres × sizes × angles with integral images.

For each angle the per-pixel strip scores of the region are turned into the rectangle frame (closing axis along
+y′, :mod:`app.core.features.search_maps`) and integrated; a rectangle of size (opening o, jaw j) at top-left
(x′, y′) then has strip sums from four look-ups each, and its first-step score is

    bias + Σ_s (sum of strip s) / (pixels of strip s),

the linear scorer's log-odds (:mod:`app.core.linear_scorer`) of its strip histograms, up to sampling. Rectangles
must lie inside the region (≥ ``MIN_INSIDE`` of their pixels) and have their centre on the (dilated) foreground.
Candidates are thinned by cell non-maximum suppression — the best per (``cell_px`` cell of the centre, angle) —
and the top ``top_k`` are kept.

Angles sweep [0°, 180°) (a rectangle is symmetric under a half turn, so the thesis's 360° sweep is redundant).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from app.core.features.maps import FrameMaps
from app.core.features.search_maps import rotated_integrals, score_components
from app.core.linear_scorer import StripLinearScorer
from app.core.rectangles import normalise_angle

MIN_INSIDE = 0.97
PREFILTER = 50


@dataclass(frozen=True)
class SearchConfig:
    """First-step search parameters (pixels, degrees)."""

    angle_step_deg: float = 15.0
    stride_px: int = 4
    top_k: int = 100
    cell_px: int = 6
    foreground_dilation_px: int = 7

    def __post_init__(self) -> None:
        if not 0 < self.angle_step_deg <= 90:
            raise ValueError(f"angle_step_deg must be in (0, 90], got {self.angle_step_deg}")
        if self.stride_px < 1 or self.top_k < 1 or self.cell_px < 1:
            raise ValueError("stride_px, top_k and cell_px must be positive")

    @property
    def angles_rad(self) -> NDArray[np.float64]:
        """Search angles in [-90°, 90°) as rectangle angles, radians."""
        degrees = np.arange(0.0, 180.0, self.angle_step_deg)
        return np.asarray(normalise_angle(np.radians(degrees)), dtype=np.float64)


def search_sizes(positive_sizes_px: NDArray[np.float64]) -> NDArray[np.float64]:
    """(k, 2) opening × jaw sizes to search: openings at the 10th/37th/63rd/90th percentile of the training
    positives, jaws at their 25th/75th (eight sizes; the rectangle metric's IoU ≥ 0.25 tolerates the gaps)."""
    openings = np.percentile(positive_sizes_px[:, 0], [10, 37, 63, 90])
    jaws = np.percentile(positive_sizes_px[:, 1], [25, 75])
    return np.array([[o, j] for o in openings for j in jaws])


@dataclass(frozen=True, eq=False)
class Candidates:
    """First-step candidates, best first: ``params`` (n, 5) rectangles and ``scores`` (n,) log-odds."""

    params: NDArray[np.float64]
    scores: NDArray[np.float64]
    evaluated: int


def cell_nms(
    params: NDArray[np.float64], scores: NDArray[np.float64], cell_px: float, angle_step_rad: float
) -> NDArray[np.intp]:
    """Indices of the best-scoring rectangle per (centre cell, angle bin), best first."""
    if len(scores) == 0:
        return np.zeros(0, dtype=np.intp)
    cells = np.floor(params[:, :2] / cell_px).astype(np.int64)
    angle_bin = np.round((params[:, 2] + np.pi / 2) / angle_step_rad).astype(np.int64)
    cells -= cells.min(axis=0)
    key = (cells[:, 0] * (cells[:, 1].max() + 1) + cells[:, 1]) * (angle_bin.max() + 1) + angle_bin
    # One lexsort: by key, best score first within a key; a key's first row is its winner. (np.unique over
    # rows was 0.2 s for 100k candidates.)
    order = np.lexsort((-scores, key))
    first = np.ones(order.size, dtype=bool)
    first[1:] = key[order[1:]] != key[order[:-1]]
    winners = order[first]
    return winners[np.argsort(-scores[winners], kind="stable")]


def first_step(
    maps: FrameMaps,
    scorer: StripLinearScorer,
    sizes_px: NDArray[np.float64],
    foreground: NDArray[np.bool_] | None,
    config: SearchConfig,
) -> Candidates:
    """Score the grid of rectangles over ``maps.region`` (see the module docstring)."""
    region = maps.region
    components = score_components(maps, scorer.weights)
    allowed = None
    if foreground is not None:
        size = 2 * config.foreground_dilation_px + 1
        grown = cv2.dilate(foreground.astype(np.uint8), np.ones((size, size), np.uint8))
        allowed = region.cut(grown) > 0
    all_params, all_scores, evaluated = [], [], 0
    for angle in config.angles_rad:
        rotated = rotated_integrals(components, float(angle))
        ii = rotated.integrals
        height, width = ii.shape[1] - 1, ii.shape[2] - 1
        for opening, jaw in sizes_px:
            third = max(1, round(float(opening) / 3))
            jaw_px = max(1, round(float(jaw)))
            if 3 * third > height or jaw_px > width:
                continue
            ny = (height - 3 * third) // config.stride_px + 1
            nx = (width - jaw_px) // config.stride_px + 1

            def corner(planes: NDArray[np.float64], dy: int, dx: int, ny: int = ny, nx: int = nx) -> NDArray:
                # Strided views of the integral images at every grid position: no index arrays to gather.
                step = config.stride_px
                return planes[..., dy : dy + (ny - 1) * step + 1 : step, dx : dx + (nx - 1) * step + 1 : step]

            def box(planes: NDArray[np.float64], dy: int, rows: int, jaw_px: int = jaw_px) -> NDArray:
                return (
                    corner(planes, dy + rows, jaw_px)
                    - corner(planes, dy, jaw_px)
                    - corner(planes, dy + rows, 0)
                    + corner(planes, dy, 0)
                )

            inside = box(ii[3], 0, 3 * third) / (3 * third * jaw_px)
            ok = inside >= MIN_INSIDE
            if not ok.any():
                continue
            strip_sum = box(ii[0], 0, third) + box(ii[1], third, third) + box(ii[2], 2 * third, third)
            grid_y, grid_x = np.nonzero(ok)
            cx = grid_x * config.stride_px + (jaw_px - 1) / 2.0
            cy = grid_y * config.stride_px + (3 * third - 1) / 2.0
            centre_x = rotated.to_image[0, 0] * cx + rotated.to_image[0, 1] * cy + rotated.to_image[0, 2]
            centre_y = rotated.to_image[1, 0] * cx + rotated.to_image[1, 1] * cy + rotated.to_image[1, 2]
            score = scorer.bias + strip_sum[grid_y, grid_x] / (third * jaw_px)
            if allowed is not None:
                col = np.clip(np.rint(centre_x).astype(np.intp) - region.x0, 0, region.shape[1] - 1)
                row = np.clip(np.rint(centre_y).astype(np.intp) - region.y0, 0, region.shape[0] - 1)
                on_object = allowed[row, col]
                centre_x, centre_y, score = centre_x[on_object], centre_y[on_object], score[on_object]
            n = score.size
            evaluated += n
            if n == 0:
                continue
            all_params.append(
                np.column_stack(
                    [centre_x, centre_y, np.full(n, angle), np.full(n, 3.0 * third), np.full(n, float(jaw_px))]
                )
            )
            all_scores.append(score)
    if not all_params:
        return Candidates(params=np.zeros((0, 5)), scores=np.zeros(0), evaluated=0)
    params, scores = np.concatenate(all_params), np.concatenate(all_scores)
    if scores.size > PREFILTER * config.top_k:  # only the best few thousand can win a cell that matters
        best = np.argpartition(-scores, PREFILTER * config.top_k)[: PREFILTER * config.top_k]
        params, scores = params[best], scores[best]
    kept = cell_nms(params, scores, config.cell_px, np.radians(config.angle_step_deg))[: config.top_k]
    return Candidates(params=params[kept], scores=scores[kept], evaluated=evaluated)
