"""The search's first step: score every rectangle on a grid of centres × sizes × angles with integral images.

For each angle the per-pixel strip scores of the region are turned into the rectangle frame (closing axis along
+y′, :mod:`app.core.features.search_maps`) and integrated; a rectangle of size (opening o, jaw j) at top-left
(x′, y′) then has strip sums from four look-ups each, and its first-step score is

    bias + Σ_s (sum of strip s) / (pixels of strip s),

the linear scorer's log-odds (:mod:`app.core.linear_scorer`) of its strip histograms, up to sampling. Rectangles
must lie inside the region (≥ ``MIN_INSIDE`` of their pixels) and have their centre on the (dilated) foreground.
Candidates are thinned by cell non-maximum suppression — the best per (``cell_px`` cell of the centre, angle) —
and the top ``top_k`` are kept. With ``per_opening``, ``top_k`` is shared out equally among the searched openings
instead (each opening's boxes thinned and cut to its share on their own, then merged best first): the linear score
favours small openings, so on a large object the plain top ``top_k`` can hold no rectangle as wide as its labels
(Cornell's cereal boxes, Jacquard's wide views: ``reports/studies/refine/``).

Angles sweep [0°, 180°) (a rectangle is symmetric under a half turn, so the thesis's 360° sweep is redundant),
every 20° by default as in the thesis. Measured (image-wise 5-fold CV on the 70 dev images, each fold's model mined
with the same search, ranked by the forest alone): every 20° on full-resolution maps 92.9 % top-1 (94.3 % with
float64 integral images), every 15° 92.9 % (float64); on 2 × 2 block maps (``map_step_px = 2``, a quarter of the
per-angle work) every 15° 88.6–91.4 % over two variants. Full resolution is the default; the coarser grid stays
selectable for speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from app.core import parallel
from app.core.compiled import jit
from app.core.features.maps import FrameMaps, Region
from app.core.features.search_maps import rotated_integrals, rotation_to_map, score_components
from app.core.linear_scorer import StripLinearScorer
from app.core.rectangles import normalise_angle

MIN_INSIDE = 0.97
PREFILTER = 50


@dataclass(frozen=True)
class SearchConfig:
    """First-step search parameters (pixels, degrees); ``map_step_px`` is the score maps' grid (1 = every pixel,
    2 = means of 2 × 2 blocks), and ``stride_px`` must be a multiple of it; ``per_opening``: ``top_k`` shared out
    equally among the searched openings (see the module docstring)."""

    angle_step_deg: float = 20.0
    stride_px: int = 4
    top_k: int = 100
    cell_px: int = 6
    foreground_dilation_px: int = 7
    map_step_px: int = 1
    # Since the stop after v0006 was shipped: over the fold models of three seeds of the Cornell + Jacquard
    # object-wise CV (trained with the plain search, as v0006 was), more held-out images came out right with the
    # quota (reports/studies/refine/). False: the plain top ``top_k``, as the thesis searched.
    per_opening: bool = True

    def __post_init__(self) -> None:
        if not 0 < self.angle_step_deg <= 90:
            raise ValueError(f"angle_step_deg must be in (0, 90], got {self.angle_step_deg}")
        if self.stride_px < 1 or self.top_k < 1 or self.cell_px < 1 or self.map_step_px < 1:
            raise ValueError("stride_px, top_k, cell_px and map_step_px must be positive")
        if self.stride_px % self.map_step_px:
            raise ValueError(f"stride_px ({self.stride_px}) must be a multiple of map_step_px ({self.map_step_px})")

    @property
    def angles_rad(self) -> NDArray[np.float64]:
        """Search angles in [-90°, 90°) as rectangle angles, radians."""
        degrees = np.arange(0.0, 180.0, self.angle_step_deg)
        return np.asarray(normalise_angle(np.radians(degrees)), dtype=np.float64)


@dataclass(frozen=True, eq=False)
class Candidates:
    """First-step candidates, best first: ``params`` (n, 5) rectangles and ``scores`` (n,) log-odds."""

    params: NDArray[np.float64]
    scores: NDArray[np.float64]
    evaluated: int


def cell_nms(
    params: NDArray[np.float64],
    scores: NDArray[np.float64],
    cell_px: float,
    angle_step_rad: float,
    groups: NDArray[np.intp] | None = None,
) -> NDArray[np.intp]:
    """Indices of the best-scoring rectangle per (centre cell, angle bin), best first (ties in cell order); with
    ``groups`` (a non-negative label per rectangle), per (group, centre cell, angle bin), in group order and best
    first within each group."""
    if len(scores) == 0:
        return np.zeros(0, dtype=np.intp)
    cells = np.floor(params[:, :2] / cell_px).astype(np.int64)
    angle_bin = np.round((params[:, 2] + np.pi / 2) / angle_step_rad).astype(np.int64)
    cells -= cells.min(axis=0)
    key = (cells[:, 0] * (cells[:, 1].max() + 1) + cells[:, 1]) * (angle_bin.max() + 1) + angle_bin
    if groups is not None:
        key = groups.astype(np.int64) * (key.max() + 1) + key
    # One lexsort: by key, best score first within a key; a key's first row is its winner. (np.unique over
    # rows was 0.2 s for 100k candidates.)
    order = np.lexsort((-scores, key))
    first = np.ones(order.size, dtype=bool)
    first[1:] = key[order[1:]] != key[order[:-1]]
    winners = order[first]
    if groups is None:
        return winners[np.argsort(-scores[winners], kind="stable")]
    return winners[np.lexsort((-scores[winners], groups[winners]))]


@jit
def _score_grid(
    integrals: NDArray[np.floating],
    allowed: NDArray[np.uint8],
    thirds: NDArray[np.int64],
    jaws: NDArray[np.int64],
    stride: int,
    bias: float,
    scores: NDArray[np.float64],
    centres: NDArray[np.float64],
    sizes: NDArray[np.int64],
) -> int:
    """Score every grid box of every size on one angle's integral images (H′ + 1, W′ + 1, 4); write the boxes that
    lie inside the region and have their centre pixel on ``allowed`` (H′, W′) to the output arrays (their score,
    centre x′, y′ in map pixels, size index) and return how many were written.

    Compiled (:mod:`app.core.compiled`): the same sums as strided numpy views per size took ~100 array calls per
    angle, about half of the first step's time (line profile on a 164 × 216 region)."""
    height, width = integrals.shape[0] - 1, integrals.shape[1] - 1
    written = 0
    for k in range(thirds.size):
        third, jaw = thirds[k], jaws[k]
        if 3 * third > height or jaw > width:
            continue
        need = MIN_INSIDE * 3 * third * jaw
        inv_area = 1.0 / (third * jaw)
        half_x, half_y = (jaw - 1) // 2, (3 * third - 1) // 2
        for y0 in range(0, height - 3 * third + 1, stride):
            y3 = y0 + 3 * third
            for x0 in range(0, width - jaw + 1, stride):
                if allowed[y0 + half_y, x0 + half_x] == 0:
                    continue
                x1 = x0 + jaw
                inside = integrals[y3, x1, 3] - integrals[y3, x0, 3] - integrals[y0, x1, 3] + integrals[y0, x0, 3]
                if inside < need:
                    continue
                total = 0.0
                for strip in range(3):
                    ya, yb = y0 + strip * third, y0 + (strip + 1) * third
                    total += (
                        integrals[yb, x1, strip]
                        - integrals[yb, x0, strip]
                        - integrals[ya, x1, strip]
                        + integrals[ya, x0, strip]
                    )
                scores[written] = bias + total * inv_area
                centres[written, 0] = x0 + (jaw - 1) / 2.0
                centres[written, 1] = y0 + (3 * third - 1) / 2.0
                sizes[written] = k
                written += 1
    return written


def first_step(
    maps: FrameMaps,
    scorer: StripLinearScorer,
    sizes_px: NDArray[np.float64],
    foreground: NDArray[np.bool_] | None,
    config: SearchConfig,
    *,
    dilate: bool = True,
) -> Candidates:
    """Score the grid of rectangles over ``maps.region`` (see the module docstring). Centres must lie on
    ``foreground`` (whole frame), grown by ``config.foreground_dilation_px`` when ``dilate`` (an automatic mask
    may be tight; a user's mask or ROI is taken as given)."""
    step = config.map_step_px
    stride = config.stride_px // step  # grid stride in map pixels
    components = score_components(maps, scorer.weights, step)
    on_object = None
    allowed = np.ones(components.shape, np.uint8)
    if foreground is not None:
        on_object = maps.region.cut(foreground).view(np.uint8)
        if dilate and config.foreground_dilation_px > 0:
            size = 2 * config.foreground_dilation_px + 1
            on_object = cv2.dilate(np.ascontiguousarray(on_object), np.ones((size, size), np.uint8))
        # On the map grid a block is allowed when any of its pixels, or a neighbour's, is: the kernel's
        # centre test is then no stricter than the exact test on the image pixels below.
        h, w = components.shape
        blocks = on_object[: h * step, : w * step].reshape(h, step, w, step).max(axis=(1, 3))
        allowed = cv2.dilate(np.ascontiguousarray(blocks), np.ones((3, 3), np.uint8))
    # Box sizes on the map grid: three strips of `third` rows, `jaw` columns wide.
    thirds = np.maximum(1, np.rint(sizes_px[:, 0] / (3 * step))).astype(np.int64)
    jaws = np.maximum(1, np.rint(sizes_px[:, 1] / step)).astype(np.int64)
    angles = config.angles_rad
    canvases = [rotation_to_map(components.shape, float(angle))[1] for angle in angles]
    capacities = [
        sum(
            ((height - 3 * t) // stride + 1) * ((width - j) // stride + 1)
            for t, j in zip(thirds, jaws, strict=True)
            if 3 * t <= height and j <= width
        )
        for width, height in canvases
    ]
    # One buffer for every angle's boxes, each angle its own slice from `starts`, filled in place by the compiled
    # scorer; the angles run side by side (:mod:`app.core.parallel`), the largest canvases first.
    starts = np.concatenate([[0], np.cumsum(capacities)]).astype(np.intp)
    capacity = int(starts[-1])
    scores, centres, sizes = np.empty(capacity), np.empty((capacity, 2)), np.empty(capacity, np.int64)
    to_image = np.empty((len(angles), 2, 3))
    written = np.zeros(len(angles), np.intp)
    by_area = sorted(range(len(angles)), key=lambda a: -canvases[a][0] * canvases[a][1])

    def score_angle(order: int) -> None:
        a = by_area[order]
        rotated = rotated_integrals(components, float(angles[a]))
        to_image[a] = rotated.to_image
        start = starts[a]
        written[a] = _score_grid(
            rotated.integrals,
            rotated.warp(allowed, nearest=True),
            thirds,
            jaws,
            stride,
            scorer.bias,
            scores[start:],
            centres[start:],
            sizes[start:],
        )

    parallel.for_each(score_angle, len(angles))
    evaluated = int(written.sum())
    # The written boxes in angle order, as if one angle had followed the other in one buffer.
    chosen = np.concatenate([np.arange(starts[a], starts[a] + written[a]) for a in range(len(angles))])
    angle_index = np.repeat(np.arange(len(angles)), written)
    box = _BoxSelection(scores, centres, sizes, to_image, angles, sizes_px, maps.region, on_object, config)
    if config.per_opening:  # each opening's boxes on their own, then merged best first (ties in opening order)
        _, opening_of_size = np.unique(sizes_px[:, 0], return_inverse=True)
        groups, n_groups = opening_of_size[sizes[chosen]], int(opening_of_size.max()) + 1
    else:  # one group: the plain top top_k
        groups, n_groups = np.zeros(chosen.size, dtype=np.intp), 1
    share = -(-config.top_k // n_groups)  # rounded up: every opening its full share
    params, kept_scores = box.best(chosen, angle_index, share, groups, n_groups)
    order = np.argsort(-kept_scores, kind="stable")[: config.top_k]
    params, kept_scores = params[order], kept_scores[order]
    if kept_scores.size == 0:
        return Candidates(params=np.zeros((0, 5)), scores=np.zeros(0), evaluated=0)
    return Candidates(params=params, scores=kept_scores, evaluated=evaluated)


@dataclass(frozen=True, eq=False)
class _BoxSelection:
    """The scored boxes of one first step (buffers filled by :func:`_score_grid`, one slice per angle) and what turns
    a set of them into thinned candidates in image pixels."""

    scores: NDArray[np.float64]
    centres: NDArray[np.float64]
    sizes: NDArray[np.int64]
    to_image: NDArray[np.float64]
    angles: NDArray[np.float64]
    sizes_px: NDArray[np.float64]
    region: Region
    on_object: NDArray[np.uint8] | None
    config: SearchConfig

    def best(
        self,
        chosen: NDArray[np.intp],
        angle_index: NDArray[np.intp],
        top_k: int,
        groups: NDArray[np.intp],
        n_groups: int,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The best ``top_k`` of each group after cell non-maximum suppression of the boxes ``chosen`` (buffer
        indices, each with its angle's index and its group, of ``n_groups``), each group thinned on its own: their
        rectangles (n, 5) in image pixels and their scores, in group order and best first within each. What a call
        per group would give, concatenated, in one pass (one set of array calls for all groups, not one per group)."""
        # The boxes group by group, each group's in their order (one group: as they are; a stable sort of small
        # labels is a radix sort).
        by_group = np.arange(chosen.size) if n_groups == 1 else np.argsort(groups.astype(np.uint16), kind="stable")
        bounds = np.concatenate([[0], np.cumsum(np.bincount(groups, minlength=n_groups))])
        negated = -self.scores[chosen]
        picked = []
        for group in range(n_groups):
            members = by_group[bounds[group] : bounds[group + 1]]
            if members.size > PREFILTER * top_k:  # only the best few thousand can win a cell that matters
                members = members[np.argpartition(negated[members], PREFILTER * top_k)[: PREFILTER * top_k]]
            picked.append(members)
        members = np.concatenate([np.zeros(0, np.intp), *picked])
        chosen, angle_index, groups = chosen[members], angle_index[members], groups[members]
        # The chosen boxes' centres into the image, each by its angle's affine map.
        affine = self.to_image[angle_index]
        x, y = self.centres[chosen, 0], self.centres[chosen, 1]
        image_x = affine[:, 0, 0] * x + affine[:, 0, 1] * y + affine[:, 0, 2]
        image_y = affine[:, 1, 0] * x + affine[:, 1, 1] * y + affine[:, 1, 2]
        if self.on_object is not None:  # the exact centre test, on image pixels
            region = self.region
            col = np.clip(np.rint(image_x).astype(np.intp) - region.x0, 0, region.shape[1] - 1)
            row = np.clip(np.rint(image_y).astype(np.intp) - region.y0, 0, region.shape[0] - 1)
            keep = self.on_object[row, col] > 0
            chosen, angle_index, image_x, image_y = chosen[keep], angle_index[keep], image_x[keep], image_y[keep]
            groups = groups[keep]
        if chosen.size == 0:
            return np.zeros((0, 5)), np.zeros(0)
        # Candidates carry the sizes a full-resolution box has, whole pixels with thirds of whole pixels, whatever
        # the map grid (the fractional percentiles themselves gave 88.6 % rather than 92.9 % at 15° on
        # full-resolution maps in one image-wise CV; with the differences within a few images, kept as the earlier
        # code had it).
        sizes_px = self.sizes_px
        whole = np.column_stack(
            [3.0 * np.maximum(1, np.rint(sizes_px[:, 0] / 3)), np.maximum(1, np.rint(sizes_px[:, 1]))]
        )
        params = np.column_stack([image_x, image_y, self.angles[angle_index], whole[self.sizes[chosen]]])
        scores = self.scores[chosen]
        winners = cell_nms(params, scores, self.config.cell_px, np.radians(self.config.angle_step_deg), groups)
        # Each group's first top_k (the winners come group by group, best first within each).
        group_of = groups[winners]
        start_of_group = np.searchsorted(group_of, group_of, side="left")
        kept = winners[np.arange(winners.size) - start_of_group < top_k]
        return params[kept], scores[kept]
