"""The thesis's 17 image filters, as per-pixel maps (Jiang, Moseson & Saxena 2011; Saxena et al. 2008).

RGB → YCbCr (ITU-R BT.601, each channel scaled to [0, 1]), then:

* **colour** (2): Laws' first mask L3ᵀL3 — a 3×3 weighted local average — on Cb and on Cr;
* **texture** (9): the nine 3×3 Laws' masks, outer products of L3 = [1, 2, 1], E3 = [-1, 0, 1], S3 = [-1, 2, -1],
  on Y;
* **edges** (6): Nevatia–Babu-style 5×5 oriented step-edge masks at 0°, 30°, …, 150° on Y. Each coefficient is
  100·(2a − 1), with a the share of the pixel's area on the positive side of a line through the mask centre at that
  angle (measured like rectangle angles: from +x towards +y). This reproduces the classic integer masks (0, ±31,
  ±77, ±92, ±100 here against the published ±32, ±78, ±92, ±100), and the set of six is closed under turns by
  multiples of 30°: on an image turned by 30°, channel ``edge.θ`` plays the role of ``edge.(θ+30)``.

Each response becomes an *energy* in [0, 1] with a fixed scale, so histograms from different images compare:
colour maps and the L3ᵀL3 texture map (the only masks with a non-zero sum) are the local mean itself, in [0, 1];
the zero-sum texture and edge masks give ``|response| / (SATURATION · Σ|mask|)``, clipped to 1, where ``Σ|mask|``
is the largest response any [0, 1] image can give and ``SATURATION`` = 0.25 (a response a quarter of the maximum is
already a strong edge). Energies are then cut into ``N_BINS`` = 15 equal bins.

An edge channel's angle is the direction the edge *runs* in: ``edge.000`` responds to horizontal edges (a vertical
brightness step), ``edge.090`` to vertical ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from app.core.compiled import jit

N_BINS = 15
SATURATION = 0.25
BIN_EDGE_NUDGE = 1e-4
EDGE_ANGLES_DEG: tuple[int, ...] = (0, 30, 60, 90, 120, 150)

_LAWS_1D = {"L3": np.array([1.0, 2.0, 1.0]), "E3": np.array([-1.0, 0.0, 1.0]), "S3": np.array([-1.0, 2.0, -1.0])}


def laws_masks() -> dict[str, NDArray[np.float64]]:
    """The nine 3×3 Laws' masks, named by (vertical, horizontal) factor, e.g. ``"E3S3"`` = E3ᵀ·S3."""
    return {f"{a}{b}": np.outer(va, vb) for a, va in _LAWS_1D.items() for b, vb in _LAWS_1D.items()}


def nevatia_babu_mask(angle_deg: float, size: int = 5, supersample: int = 64) -> NDArray[np.float64]:
    """A ``size``×``size`` step-edge mask for an edge running at ``angle_deg`` (image frame, x right, y down).

    Coefficients are 100·(2a − 1) with a the pixel's area share on the positive side of the edge line, computed
    by ``supersample``² point sampling.
    """
    theta = np.radians(angle_deg)
    normal = np.array([-np.sin(theta), np.cos(theta)])  # (x, y): perpendicular to the edge
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    centre = (size - 1) / 2
    mask = np.empty((size, size))
    for row in range(size):
        for col in range(size):
            xs = col - centre + offsets[None, :]
            ys = row - centre + offsets[:, None]
            side = xs * normal[0] + ys * normal[1]
            share = np.mean(side > 0) + 0.5 * np.mean(side == 0)
            mask[row, col] = 100.0 * (2.0 * share - 1.0)
    return np.round(mask)


def filter_names() -> list[str]:
    """Channel names in map order: ``colour.Cb, colour.Cr, texture.L3L3 … texture.S3S3, edge.000 … edge.150``."""
    return (
        ["colour.Cb", "colour.Cr"]
        + [f"texture.{name}" for name in laws_masks()]
        + [f"edge.{angle:03d}" for angle in EDGE_ANGLES_DEG]
    )


def _energy_kernels() -> list[tuple[NDArray[np.float32], float]]:
    """(kernel, energy scale) for the 15 Y-channel filters, texture first, then edges."""
    kernels = list(laws_masks().values()) + [nevatia_babu_mask(a) for a in EDGE_ANGLES_DEG]
    return [(k.astype(np.float32), float(np.abs(k).sum() * (1.0 if abs(k.sum()) > 0 else SATURATION))) for k in kernels]


_KERNELS = _energy_kernels()
_AVERAGE = (laws_masks()["L3L3"] / 16.0).astype(np.float32)  # L3ᵀL3 normalised to a weighted mean


@dataclass(frozen=True, eq=False)
class FilterMaps:
    """Per-pixel filter energies in [0, 1], ``energy`` (17, H, W) float32, and their bin indices (17, H, W) uint8."""

    energy: NDArray[np.float32]
    bins: NDArray[np.uint8]

    @property
    def names(self) -> list[str]:
        """Channel names, see :func:`filter_names`."""
        return filter_names()


def ycbcr(rgb: NDArray[np.uint8]) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
    """uint8 RGB (H, W, 3) → float32 Y, Cb, Cr (H, W) each in [0, 1] (BT.601, as OpenCV computes it)."""
    y, cr, cb = cv2.split(cv2.cvtColor(rgb, cv2.COLOR_RGB2YCrCb))
    return tuple(channel.astype(np.float32) * np.float32(1.0 / 255.0) for channel in (y, cb, cr))  # type: ignore[return-value]


def to_bins(energy: NDArray[np.floating], n_bins: int = N_BINS) -> NDArray[np.uint8]:
    """Energies in [0, 1] → bin indices 0 … n_bins-1 (1.0 falls in the last bin).

    Filter energies of 8-bit images often fall exactly on a bin edge (e.g. 17/255 · 15 = 1), where the last bit
    of the convolution's rounding — which changes with the summation order, e.g. for a turned image — would pick
    the bin. A nudge of ``BIN_EDGE_NUDGE`` (10⁻⁴ of a bin) puts such values in the upper bin whatever the rounding.
    """
    scaled = np.asarray(energy, dtype=np.float32) * np.float32(n_bins) + np.float32(BIN_EDGE_NUDGE)
    return np.minimum(scaled.astype(np.uint8), np.uint8(n_bins - 1))


@jit
def _clip_and_bin(energy: NDArray[np.float32], n_bins: int) -> NDArray[np.uint8]:
    """Clip ``energy`` to [0, 1] in place and return :func:`to_bins` of it, in one pass (float32 arithmetic, as
    numpy does it, so the bins are the same bits; the two numpy passes cost 3 of the filters' 5.6 ms)."""
    flat = energy.reshape(-1)
    bins = np.empty(flat.size, dtype=np.uint8)
    scale, nudge = np.float32(n_bins), np.float32(BIN_EDGE_NUDGE)
    zero, one = np.float32(0.0), np.float32(1.0)
    for i in range(flat.size):
        value = min(max(flat[i], zero), one)
        flat[i] = value
        bins[i] = min(np.uint8(value * scale + nudge), n_bins - 1)
    return bins.reshape(energy.shape)


def filter_maps(rgb: NDArray[np.uint8]) -> FilterMaps:
    """All 17 filter energies and bins for an RGB image (borders reflect, as OpenCV's default)."""
    y, cb, cr = ycbcr(rgb)
    h, w = y.shape
    energy = np.empty((17, h, w), dtype=np.float32)
    # Filter straight into the output planes and finish each in place: the element-wise passes, not the
    # convolutions, dominated a first version (measured: 7.5 ms of filtering in ~30 ms).
    cv2.filter2D(cb, cv2.CV_32F, _AVERAGE, dst=energy[0])
    cv2.filter2D(cr, cv2.CV_32F, _AVERAGE, dst=energy[1])
    for k, (kernel, scale) in enumerate(_KERNELS, start=2):
        plane = energy[k]
        cv2.filter2D(y, cv2.CV_32F, kernel, dst=plane)
        np.abs(plane, out=plane)
        plane *= np.float32(1.0 / scale)
    bins = _clip_and_bin(energy, N_BINS)
    return FilterMaps(energy=energy, bins=bins)
