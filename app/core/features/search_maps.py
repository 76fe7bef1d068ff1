"""Per-pixel score maps and per-angle integral images, so a linear score over strip histograms costs O(1) per
rectangle (the fast first step of the search, issue #5).

A linear scorer over the strip histograms of the 20 additive channels has weights ``W[c, s, b]`` (channel in the
rectangle's frame, strip, bin). Since a histogram is a pixel count divided by the strip's pixel count, its score is

    Σ_s (1 / |strip s|) Σ_{pixels q in strip s} score_s(q),   score_s(q) = Σ_c W[c, s, bin_c(q)],

where ``bin_c(q)`` is read from the *image* channel that plays channel ``c``'s role at the rectangle's angle
(:mod:`app.core.features.orientation`). The permutation only changes the edge channels (six cyclic shifts) and the
texture channels (transposed or not), so per frame we build, for each strip, one map of the orientation-free
channels, two texture maps and six edge maps (:func:`score_components`); an angle's three score maps are then two
additions (:func:`angle_score_maps`). :func:`rotated_integrals` turns them into the rectangle frame (closing axis
vertical) and takes integral images; any axis-aligned strip sum in that frame is then four look-ups.

The maps may be built on a coarser grid: ``step_px = 2`` averages the per-pixel scores over 2 × 2 blocks, so every
per-angle operation costs a quarter and box edges fall on the block grid. (Reading every second pixel's bins
instead was tried: its rectangle scores were off the exact ones by 0.8–3 log-odds, the block means by ~0.08.)

Missing cloud cues score 0. Rotation of the float score maps is bilinear; the permutation of the oriented channels
is exact at multiples of 30° and uses the nearest multiple otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from app.core import parallel
from app.core.compiled import jit
from app.core.features.image_filters import N_BINS
from app.core.features.maps import N_CHANNELS, N_IMAGE_CHANNELS, FrameMaps, Region
from app.core.features.orientation import EDGE_CHANNELS, TRANSPOSED, TURNING_TEXTURES, edge_shift, quarter_turned
from app.core.features.strips import STRIPS

_N_EDGES = len(EDGE_CHANNELS)


@dataclass(frozen=True, eq=False)
class ScoreComponents:
    """Per-frame partial score maps over ``region``, channel-last (h, w, 4) float32: the three strips' scores
    and a fourth plane that is 1 in ``fixed`` and 0 elsewhere, so that every angle's sum carries the region's
    inside mask along (channel-last so the sum feeds ``cv2.warpAffine`` without a transposing copy).

    Attributes:
        region: the image pixels covered.
        step_px: image pixels per map pixel along each axis; map pixel (i, j) is image pixel
            (region.y0 + step·i, region.x0 + step·j) and stands for the step × step block from there.
        fixed: the channels whose meaning does not turn (colour, cloud cues, and the symmetric textures).
        texture: (2, h, w, 4) the turning textures read straight (0) or transposed (1).
        edges: (6, h, w, 4) the edge channels for each cyclic shift of the six orientations.
    """

    region: Region
    step_px: int
    fixed: NDArray[np.float32]
    texture: NDArray[np.float32]
    edges: NDArray[np.float32]

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) of the maps, in map pixels."""
        return (self.fixed.shape[0], self.fixed.shape[1])


@dataclass(frozen=True, eq=False)
class RotatedIntegrals:
    """Integral images of an angle's score maps in the rectangle frame (closing axis along +y′).

    Attributes:
        angle_rad: the rectangle angle these serve.
        integrals: (H′ + 1, W′ + 1, 3 strips + 1) float32, channel-last; the last plane integrates a map that is 1
            inside the region, to tell how much of a rectangle lies inside it.
        to_map: 2×3 affine from rotated pixel (x′, y′) to map pixel (x, y).
        to_image: 2×3 affine from rotated pixel (x′, y′) to image position (x, y).
    """

    angle_rad: float
    integrals: NDArray[np.float32]
    to_map: NDArray[np.float64]
    to_image: NDArray[np.float64]

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the rotated canvas, in map pixels."""
        return (self.integrals.shape[1] - 1, self.integrals.shape[0] - 1)

    def warp(self, image: NDArray, *, nearest: bool = False) -> NDArray:
        """A map-grid array (h, w[, c]) turned into this rectangle frame, zeros outside the maps."""
        flags = (cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR) | cv2.WARP_INVERSE_MAP
        return cv2.warpAffine(image, self.to_map, self.size, flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


#: Values a channel's bin takes in a combined index: the 15 bins and one for a missing cloud cue.
_BASE = N_BINS + 1
#: Channels read together by one gather (16³ = 4096 table rows fit in uint16 indices and in cache).
_GROUP = 3


class _StripScorer:
    """Σ over image channels k of W[rect channel, s, bin_k], channel-last (h, w, 4) with zeros in plane 3.

    Channels are read three at a time: the index (b₁·16 + b₂)·16 + b₃ picks a row of a table that holds the sum
    of the three channels' weights, so one gather does the work of three (measured: the per-frame components took
    4.2 ms on a 164 × 216 region with one gather per channel; 2.6–2.9 ms so on the 200 × 200 region of
    ``make bench`` with one ``np.take`` per group, 1.5 ms with all groups summed in one compiled pass). Index maps
    and tables are cached per channel triple, since the edge shifts and the texture transposes reuse them."""

    def __init__(self, bins: NDArray[np.uint8], weights: NDArray[np.float32]) -> None:
        self.bins = bins
        self.weights = weights
        self._indices: dict[tuple[int, ...], NDArray[np.uint16]] = {}
        self._tables: dict[tuple[int, ...], NDArray[np.float32]] = {}

    def _index(self, channels: tuple[int, ...]) -> NDArray[np.uint16]:
        if channels not in self._indices:
            index = np.zeros(self.bins.shape[1:], dtype=np.uint16)
            for c in channels:
                b = self.bins[c] if c < N_IMAGE_CHANNELS else np.minimum(self.bins[c], N_BINS)  # MISSING_BIN → 15
                index *= _BASE
                index += b
            self._indices[channels] = index
        return self._indices[channels]

    def _table(self, rect_channels: tuple[int, ...]) -> NDArray[np.float32]:
        if rect_channels not in self._tables:
            # padded[c]: (16, 4) — the channel's weights per bin for the three strips, a zero row for a missing
            # cue and a zero fourth plane; the table is their outer sum over the group's channels.
            table = np.zeros((1,) * len(rect_channels) + (len(STRIPS) + 1,), dtype=np.float32)
            for position, c in enumerate(rect_channels):
                padded = np.zeros((_BASE, len(STRIPS) + 1), dtype=np.float32)
                padded[:N_BINS, : len(STRIPS)] = self.weights[c].T
                shape = [1] * len(rect_channels) + [len(STRIPS) + 1]
                shape[position] = _BASE
                table = table + padded.reshape(shape)
            self._tables[rect_channels] = table.reshape(-1, len(STRIPS) + 1)
        return self._tables[rect_channels]

    def __call__(self, image_to_rect: list[tuple[int, int]], out: NDArray[np.float32]) -> None:
        """Write the score planes of ``image_to_rect`` (image channel, rectangle channel) pairs to ``out``."""
        groups = [image_to_rect[start : start + _GROUP] for start in range(0, len(image_to_rect), _GROUP)]
        indices = [self._index(tuple(i for i, _ in group)) for group in groups]
        tables = [self._table(tuple(r for _, r in group)) for group in groups]
        _gather_sum(tuple(tables), tuple(indices), out)


@jit
def _gather_sum(
    tables: tuple[NDArray[np.float32], ...], indices: tuple[NDArray[np.uint16], ...], out: NDArray[np.float32]
) -> None:
    """out[y, x] = Σ_g tables[g][indices[g][y, x]] for (R, 4) tables: one pass over the pixels for all groups.

    Compiled (:mod:`app.core.compiled`) rather than ``np.take`` per group: numpy's take holds the GIL, so the
    score planes' gathers could not run side by side, and each take plus its sum was two passes over memory."""
    h, w = out.shape[0], out.shape[1]
    for y in range(h):
        for x in range(w):
            s0 = s1 = s2 = s3 = np.float32(0.0)
            for g in range(len(tables)):
                row = indices[g][y, x]
                s0 += tables[g][row, 0]
                s1 += tables[g][row, 1]
                s2 += tables[g][row, 2]
                s3 += tables[g][row, 3]
            out[y, x, 0], out[y, x, 1], out[y, x, 2], out[y, x, 3] = s0, s1, s2, s3


def score_components(maps: FrameMaps, weights: NDArray[np.floating], step_px: int = 1) -> ScoreComponents:
    """Partial score maps of ``maps`` for strip-histogram weights (20, 3, 15) in the rectangle frame, averaged over
    ``step_px`` × ``step_px`` blocks (a trailing row or column that fills no block is dropped)."""
    w = np.asarray(weights, dtype=np.float32)
    if w.shape != (N_CHANNELS, len(STRIPS), N_BINS):
        raise ValueError(f"weights must be ({N_CHANNELS}, {len(STRIPS)}, {N_BINS}), got {w.shape}")
    if step_px < 1:
        raise ValueError(f"step_px must be positive, got {step_px}")
    h, w_px = (n - n % step_px for n in maps.region.shape)
    strip_score = _StripScorer(maps.bins[:, :h, :w_px], w)
    fixed = [c for c in range(N_CHANNELS) if c not in EDGE_CHANNELS and c not in TURNING_TEXTURES]
    first = EDGE_CHANNELS[0]
    # Planes in one array: 0 the fixed channels, 1–2 the textures straight and transposed, 3 + k edge shift k
    # (rectangle edge j reads image edge (j + k) mod 6). Nine independent gathers, run side by side; the two
    # shifts k and k + 3 that share index maps are far apart in the order, so they rarely build one twice.
    jobs = [
        [(c, c) for c in fixed],
        [(c, c) for c in TURNING_TEXTURES],
        [(int(TRANSPOSED[c]), c) for c in TURNING_TEXTURES],
        *([(first + (j + k) % _N_EDGES, first + j) for j in range(_N_EDGES)] for k in range(_N_EDGES)),
    ]
    planes = np.empty((len(jobs), h, w_px, len(STRIPS) + 1), dtype=np.float32)
    parallel.for_each(lambda i: strip_score(jobs[i], planes[i]), len(jobs))
    planes[0, ..., len(STRIPS)] = 1.0
    if step_px > 1:
        planes = _block_means(planes, step_px)
    return ScoreComponents(
        region=maps.region, step_px=step_px, fixed=planes[0], texture=planes[1:3], edges=planes[3 : 3 + _N_EDGES]
    )


def _block_means(planes: NDArray[np.float32], step_px: int) -> NDArray[np.float32]:
    """Means over step × step blocks of (…, h, w, 4) maps whose h and w are multiples of the step."""
    h, w = planes.shape[-3:-1]
    size = (w // step_px, h // step_px)
    if planes.ndim == 3:
        return cv2.resize(planes, size, interpolation=cv2.INTER_AREA)
    return np.stack([cv2.resize(p, size, interpolation=cv2.INTER_AREA) for p in planes])


def angle_score_maps(components: ScoreComponents, angle_rad: float) -> NDArray[np.float32]:
    """(3, h, w) per-pixel strip scores, on the map grid over the region, for rectangles at ``angle_rad``."""
    return _angle_planes(components, angle_rad)[..., : len(STRIPS)].transpose(2, 0, 1)


def _angle_planes(components: ScoreComponents, angle_rad: float) -> NDArray[np.float32]:
    transposed = int(quarter_turned(angle_rad))
    shift = int(edge_shift(angle_rad))
    return components.fixed + components.texture[transposed] + components.edges[shift]


def rotation_to_map(shape: tuple[int, int], angle_rad: float) -> tuple[NDArray[np.float64], tuple[int, int]]:
    """The 2×3 affine from rectangle-frame pixels to the pixels of maps of ``shape`` (h, w) for ``angle_rad``, and
    the rotated size (width, height) that holds the whole map."""
    cos_a, sin_a = math.cos(angle_rad), math.sin(angle_rad)
    # Rectangle-frame axes in the image: x′ → jaw direction e = (sin a, −cos a), y′ → closing d = (cos a, sin a).
    # Plain floats: this runs once per angle, where numpy's per-call overhead was most of its cost.
    h, w = shape
    corners = ((-0.5, -0.5), (w - 0.5, -0.5), (-0.5, h - 0.5), (w - 0.5, h - 0.5))
    along_e = [sin_a * x - cos_a * y for x, y in corners]
    along_d = [cos_a * x + sin_a * y for x, y in corners]
    low_e, low_d = min(along_e), min(along_d)
    size = (math.ceil(max(along_e) - low_e), math.ceil(max(along_d) - low_d))
    # p = axes @ (q + low + 0.5) for rotated pixel centre q, axes = [e d].
    qe, qd = low_e + 0.5, low_d + 0.5
    affine = np.array([[sin_a, cos_a, sin_a * qe + cos_a * qd], [-cos_a, sin_a, -cos_a * qe + sin_a * qd]])
    return affine, size


def rotated_integrals(components: ScoreComponents, angle_rad: float) -> RotatedIntegrals:
    """Score maps for ``angle_rad`` turned into the rectangle frame, with integral images."""
    to_map, size = rotation_to_map(components.shape, angle_rad)
    stacked = _angle_planes(components, angle_rad)
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    rotated = cv2.warpAffine(stacked, to_map, size, flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    # float32 sums: on a 270 × 270 canvas they differ from float64 by < 1e-4 in a rectangle's log-odds (measured
    # 5e-5 at most, same candidates) and halve the memory traffic of the search's largest per-angle step.
    integrals = cv2.integral(rotated, sdepth=cv2.CV_32F)
    step, half = components.step_px, (components.step_px - 1) / 2.0
    to_image = step * to_map
    to_image[:, 2] += (components.region.x0 + half, components.region.y0 + half)
    return RotatedIntegrals(angle_rad=float(angle_rad), integrals=integrals, to_map=to_map, to_image=to_image)
