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

Missing cloud cues score 0. Rotation of the float score maps is bilinear; the permutation of the oriented channels
is exact at multiples of 30° and uses the nearest multiple otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from app.core.features.image_filters import N_BINS
from app.core.features.maps import N_CHANNELS, FrameMaps, Region
from app.core.features.orientation import EDGE_CHANNELS, TRANSPOSED, TURNING_TEXTURES, edge_shift, quarter_turned
from app.core.features.strips import STRIPS

_N_EDGES = len(EDGE_CHANNELS)


@dataclass(frozen=True, eq=False)
class ScoreComponents:
    """Per-frame partial score maps over ``region``, channel-last (h, w, 4) float32: the three strips' scores
    and a fourth plane that is 1 in ``fixed`` and 0 elsewhere, so that every angle's sum carries the region's
    inside mask along (channel-last so the sum feeds ``cv2.warpAffine`` without a transposing copy).

    Attributes:
        fixed: the channels whose meaning does not turn (colour, cloud cues, and the symmetric textures).
        texture: (2, h, w, 4) the turning textures read straight (0) or transposed (1).
        edges: (6, h, w, 4) the edge channels for each cyclic shift of the six orientations.
    """

    region: Region
    fixed: NDArray[np.float32]
    texture: NDArray[np.float32]
    edges: NDArray[np.float32]


@dataclass(frozen=True, eq=False)
class RotatedIntegrals:
    """Integral images of an angle's score maps in the rectangle frame (closing axis along +y′).

    Attributes:
        angle_rad: the rectangle angle these serve.
        integrals: (3 strips + 1, H′ + 1, W′ + 1) float64; the last plane integrates a map that is 1 inside the
            region, to tell how much of a rectangle lies inside it.
        to_image: 2×3 affine map from rotated pixel (x′, y′) to image pixel (x, y).
    """

    angle_rad: float
    integrals: NDArray[np.float64]
    to_image: NDArray[np.float64]


def _strip_score(maps: FrameMaps, weights: NDArray[np.float32], image_to_rect: dict[int, int]) -> NDArray[np.float32]:
    """(h, w, 4): Σ over the given image channels k of W[rect channel, s, bin_k] in planes 0…2, zeros in 3."""
    out = np.zeros((*maps.region.shape, len(STRIPS) + 1), dtype=np.float32)
    table = np.zeros((256, len(STRIPS) + 1), dtype=np.float32)  # row = bin; MISSING_BIN's row stays 0
    for image_channel, rect_channel in image_to_rect.items():
        table[:N_BINS, : len(STRIPS)] = weights[rect_channel].T
        # One row gather gives all three strips' values channel-last: a third of the per-strip look-ups.
        out += np.take(table, maps.bins[image_channel], axis=0)
    return out


def score_components(maps: FrameMaps, weights: NDArray[np.floating]) -> ScoreComponents:
    """Partial score maps of ``maps`` for strip-histogram weights (20, 3, 15) in the rectangle frame."""
    w = np.asarray(weights, dtype=np.float32)
    if w.shape != (N_CHANNELS, len(STRIPS), N_BINS):
        raise ValueError(f"weights must be ({N_CHANNELS}, {len(STRIPS)}, {N_BINS}), got {w.shape}")
    edge_first = EDGE_CHANNELS[0]
    fixed = [c for c in range(N_CHANNELS) if c not in EDGE_CHANNELS and c not in TURNING_TEXTURES]
    texture = np.stack(
        [
            _strip_score(maps, w, {c: c for c in TURNING_TEXTURES}),
            _strip_score(maps, w, {int(TRANSPOSED[c]): c for c in TURNING_TEXTURES}),
        ]
    )
    # Shift k: rectangle edge j reads image edge (j + k) mod 6.
    edges = np.stack(
        [
            _strip_score(maps, w, {edge_first + (j + k) % _N_EDGES: edge_first + j for j in range(_N_EDGES)})
            for k in range(_N_EDGES)
        ]
    )
    fixed_scores = _strip_score(maps, w, {c: c for c in fixed})
    fixed_scores[..., len(STRIPS)] = 1.0
    return ScoreComponents(region=maps.region, fixed=fixed_scores, texture=texture, edges=edges)


def angle_score_maps(components: ScoreComponents, angle_rad: float) -> NDArray[np.float32]:
    """(3, h, w) per-pixel strip scores, image frame over the region, for rectangles at ``angle_rad``."""
    return _angle_planes(components, angle_rad)[..., : len(STRIPS)].transpose(2, 0, 1)


def _angle_planes(components: ScoreComponents, angle_rad: float) -> NDArray[np.float32]:
    transposed = int(quarter_turned(angle_rad))
    shift = int(edge_shift(angle_rad))
    return components.fixed + components.texture[transposed] + components.edges[shift]


def rotation_to_image(region: Region, angle_rad: float) -> tuple[NDArray[np.float64], tuple[int, int]]:
    """The 2×3 affine from rectangle-frame pixels to region pixels for ``angle_rad``, and the rotated size
    (width, height) that holds the whole region."""
    cos_a, sin_a = np.cos(angle_rad), np.sin(angle_rad)
    # Rectangle-frame axes in the image: x′ → jaw direction e = (sin a, −cos a), y′ → closing d = (cos a, sin a).
    axes = np.array([[sin_a, cos_a], [-cos_a, sin_a]])  # columns e, d
    h, w = region.shape
    corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
    rotated = corners @ axes  # rows: (e·p, d·p)
    low = rotated.min(axis=0)
    size = np.ceil(rotated.max(axis=0) - low).astype(int)
    # p = axes @ (q + low + 0.5) for rotated pixel centre q.
    affine = np.hstack([axes, (axes @ (low + 0.5))[:, None]])
    return affine, (int(size[0]), int(size[1]))


def rotated_integrals(components: ScoreComponents, angle_rad: float) -> RotatedIntegrals:
    """Score maps for ``angle_rad`` turned into the rectangle frame, with integral images."""
    region = components.region
    affine, size = rotation_to_image(region, angle_rad)
    stacked = _angle_planes(components, angle_rad)
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    rotated = cv2.warpAffine(stacked, affine, size, flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    integrals = cv2.integral(rotated, sdepth=cv2.CV_64F).transpose(2, 0, 1)
    to_image = affine.copy()
    to_image[:, 2] += (region.x0, region.y0)
    return RotatedIntegrals(angle_rad=float(angle_rad), integrals=np.ascontiguousarray(integrals), to_image=to_image)
