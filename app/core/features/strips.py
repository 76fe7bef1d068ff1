"""A rectangle's three strips, sampled on a fixed grid, and their normalised histograms and ratio features.

In the rectangle's frame the gripper closes along +y (see :mod:`app.core.features.orientation`); the rectangle is
cut across the closing axis into three equal strips: **top** and **bot** (where the jaws go) and **mid** (what is
held). ``top`` is the end towards −closing direction, i.e. towards −(cos a, sin a) for angle ``a``.

Each rectangle is sampled on a ``SAMPLES_ALONG_CLOSING`` × ``SAMPLES_ALONG_JAW`` grid of cell centres (24 × 12:
96 samples per strip whatever the rectangle's size, about one per 2 px on Cornell's ~50 × 25 px rectangles),
nearest pixel, so the cost per rectangle is fixed and every histogram has the same number of votes. A histogram
is the share of a strip's *valid* samples in each bin (samples outside the maps, or with a missing cloud cue, do
not vote), so it sums to 1, or is all zeros when nothing in the strip is valid — it does not depend on the
rectangle's area.

Ratio ("non-linear") features compare the jaws' strips with the middle one, per channel and bin, with
``RATIO_EPSILON`` = 0.01 (1 % of a strip's samples) keeping them finite:

    T_M = (T + ε) / (M + ε),   B_M = (B + ε) / (M + ε),   TB_M = (T + ε)(B + ε) / (M + ε),

so each lies in [ε / (1 + ε), (1 + ε)² / ε] ≈ [0.0099, 102].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.core.compiled import jit
from app.core.features.image_filters import N_BINS
from app.core.features.maps import FrameMaps, Region
from app.core.features.orientation import rectangle_channels

STRIPS: tuple[str, ...] = ("top", "mid", "bot")
RATIOS: tuple[str, ...] = ("T_M", "B_M", "TB_M")
SAMPLES_ALONG_CLOSING = 24
SAMPLES_ALONG_JAW = 12
RATIO_EPSILON = 0.01


def _unit_grid() -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int32]]:
    """The sample grid of a unit rectangle, closing-major: offsets along closing (top first) and across, in
    [−½, ½], and each sample's strip; read-only module constants (rebuilding them was a third of the sampling)."""
    t = (np.arange(SAMPLES_ALONG_CLOSING) + 0.5) / SAMPLES_ALONG_CLOSING - 0.5
    u = (np.arange(SAMPLES_ALONG_JAW) + 0.5) / SAMPLES_ALONG_JAW - 0.5
    tt, uu = np.meshgrid(t, u, indexing="ij")
    strip = np.repeat(np.arange(len(STRIPS), dtype=np.int32), SAMPLES_ALONG_CLOSING * SAMPLES_ALONG_JAW // len(STRIPS))
    arrays = (tt.ravel(), uu.ravel(), strip)
    for a in arrays:
        a.setflags(write=False)
    return arrays


_GRID_ALONG, _GRID_ACROSS, _GRID_STRIP = _unit_grid()


@dataclass(frozen=True, eq=False)
class StripSamples:
    """Sample positions of n rectangles, S = closing × jaw samples each, relative to a :class:`Region`.

    Attributes:
        rows, cols: (n, S) intp pixel indices into the region's arrays (clipped into range).
        inside: (n, S) bool, whether the sample falls inside the region.
        strip: (S,) intp strip index (0 top, 1 mid, 2 bot) of each sample.
    """

    rows: NDArray[np.intp]
    cols: NDArray[np.intp]
    inside: NDArray[np.bool_]
    strip: NDArray[np.int32]


def sample_points_xy(params: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
    """Grid sample positions (n, S, 2) as image (x, y) for rectangles (n, 5) ``x, y, angle, opening_px, jaw_px``,
    closing-major, and each sample's strip index (S,)."""
    p = np.asarray(params, dtype=np.float64).reshape(-1, 5)
    cos_a, sin_a = np.cos(p[:, 2])[:, None], np.sin(p[:, 2])[:, None]
    along = _GRID_ALONG[None, :] * p[:, 3:4]
    across = _GRID_ACROSS[None, :] * p[:, 4:5]
    # closing direction d = (cos a, sin a); jaw direction e = (sin a, −cos a), so (e, d) is a proper rotation.
    points = np.empty((p.shape[0], _GRID_ALONG.size, 2))
    points[..., 0] = p[:, 0:1] + along * cos_a + across * sin_a
    points[..., 1] = p[:, 1:2] + along * sin_a - across * cos_a
    return points, _GRID_STRIP


def strip_samples(params: NDArray[np.float64], region: Region) -> StripSamples:
    """Nearest-pixel sample indices of rectangles (n, 5) into the arrays of ``region``."""
    points, strip = sample_points_xy(params)
    cols = np.rint(points[..., 0]).astype(np.intp) - region.x0
    rows = np.rint(points[..., 1]).astype(np.intp) - region.y0
    h, w = region.shape
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    return StripSamples(rows=np.clip(rows, 0, h - 1), cols=np.clip(cols, 0, w - 1), inside=inside, strip=strip)


@jit
def _count_strips(
    bins: NDArray[np.uint8],
    channels: NDArray[np.int64],
    rows: NDArray[np.intp],
    cols: NDArray[np.intp],
    inside: NDArray[np.bool_],
    strip: NDArray[np.int32],
) -> NDArray[np.float32]:
    """(n, C, 3, 15) normalised counts of ``bins`` (C, h, w) at each rectangle's samples, channel c of rectangle r
    read from image channel ``channels[r, c]``; samples outside the region or with a missing value do not vote."""
    n, n_samples = rows.shape
    n_channels = channels.shape[1]
    counts = np.zeros((n, n_channels, 3, N_BINS), dtype=np.float32)
    for r in range(n):
        for k in range(n_samples):
            if not inside[r, k]:
                continue
            row, col, s = rows[r, k], cols[r, k], strip[k]
            for c in range(n_channels):
                b = bins[channels[r, c], row, col]
                if b < N_BINS:
                    counts[r, c, s, b] += 1.0
        for c in range(n_channels):
            for s in range(3):
                total = counts[r, c, s].sum()
                if total > 0:
                    counts[r, c, s] /= total
    return counts


def strip_histograms(maps: FrameMaps, params: NDArray[np.float64], samples: StripSamples) -> NDArray[np.float32]:
    """(n, 20, 3, 15) float32 strip histograms of all additive channels, in each rectangle's frame.

    A compiled loop (:mod:`app.core.compiled`): the vectorised version (one flat gather of every sample's 20 bins,
    then one bincount) was 4.7 ms for 100 rectangles, most of it building and counting a 576k-entry key array."""
    channels = rectangle_channels(np.asarray(params, dtype=np.float64).reshape(-1, 5)[:, 2]).astype(np.int64)
    return _count_strips(maps.bins, channels, samples.rows, samples.cols, samples.inside, samples.strip)


def ratio_features(histograms: NDArray[np.floating]) -> NDArray[np.float32]:
    """(…, 3 strips, bins) histograms → (…, 3 ratios ``T_M, B_M, TB_M``, bins), see the module docstring."""
    eps = np.float32(RATIO_EPSILON)
    top, mid, bot = (histograms[..., k, :] + eps for k in range(len(STRIPS)))
    return np.stack([top / mid, bot / mid, top * bot / mid], axis=-2).astype(np.float32)
