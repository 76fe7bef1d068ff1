"""Per-pixel feature maps of one frame over a region: the 20 additive channels' bins, plus normals and points.

The 20 *additive channels* are the 17 image filters (:mod:`app.core.features.image_filters`) and the 3 cloud cues
(:mod:`app.core.features.cloud_cues`), in that order. A strip histogram of any rectangle is a count of these
per-pixel bins, which is what lets the search (issue #5) score every rectangle with integral images.

Maps are computed over a :class:`Region` — the object's neighbourhood, not the whole frame — because the
surface fit is the dominant cost (measured: ~100 ms for 640×480, ~6 ms for 200×200). Each input is read over the
region padded by the widest window that feeds it, so a region's maps equal the same pixels of whole-frame maps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.core import parallel
from app.core.features.cloud_cues import CLOUD_CUES, MISSING_BIN, RELIEF_WINDOW_PX, CloudCues, cloud_cues, relief_map
from app.core.features.image_filters import filter_maps, filter_names
from app.core.features.surface import WINDOW_PX, SurfaceMaps, surface_maps
from app.core.rgbd import RGBDFrame

#: Padding for the 5×5 edge masks and the 7×7 surface window (pixels).
_LOCAL_PAD_PX = max(5, WINDOW_PX) // 2 + 1
_RELIEF_PAD_PX = RELIEF_WINDOW_PX // 2 + 1


def channel_names() -> list[str]:
    """The 20 additive channels in map order: 17 image filters, then ``depth, normal, curvature``."""
    return filter_names() + list(CLOUD_CUES)


N_IMAGE_CHANNELS = len(filter_names())
N_CHANNELS = N_IMAGE_CHANNELS + len(CLOUD_CUES)


@dataclass(frozen=True, slots=True)
class Region:
    """Pixel bounds ``[x0, x1) × [y0, y1)`` in the image frame."""

    x0: int
    y0: int
    x1: int
    y1: int

    def __post_init__(self) -> None:
        if self.x1 <= self.x0 or self.y1 <= self.y0:
            raise ValueError(f"empty region x [{self.x0}, {self.x1}) y [{self.y0}, {self.y1})")

    @classmethod
    def whole(cls, shape: tuple[int, int]) -> Region:
        """The whole image of shape (height, width)."""
        return cls(0, 0, shape[1], shape[0])

    @classmethod
    def around(cls, points_xy: NDArray[np.floating], shape: tuple[int, int], margin_px: int = 2) -> Region:
        """The bounding box of points (…, 2) as (x, y), grown by ``margin_px`` and clipped to the image."""
        pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
        h, w = shape
        x0 = int(np.clip(np.floor(pts[:, 0].min()) - margin_px, 0, w - 1))
        y0 = int(np.clip(np.floor(pts[:, 1].min()) - margin_px, 0, h - 1))
        x1 = int(np.clip(np.ceil(pts[:, 0].max()) + margin_px + 1, x0 + 1, w))
        y1 = int(np.clip(np.ceil(pts[:, 1].max()) + margin_px + 1, y0 + 1, h))
        return cls(x0, y0, x1, y1)

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) in pixels."""
        return (self.y1 - self.y0, self.x1 - self.x0)

    def padded(self, pad_px: int, shape: tuple[int, int]) -> Region:
        """This region grown by ``pad_px`` on every side, clipped to an image of ``shape``."""
        h, w = shape
        return Region(
            max(0, self.x0 - pad_px), max(0, self.y0 - pad_px), min(w, self.x1 + pad_px), min(h, self.y1 + pad_px)
        )

    def slices_in(self, outer: Region) -> tuple[slice, slice]:
        """(rows, cols) slices that cut this region out of arrays covering ``outer``."""
        return (slice(self.y0 - outer.y0, self.y1 - outer.y0), slice(self.x0 - outer.x0, self.x1 - outer.x0))

    def cut(self, image: NDArray) -> NDArray:
        """This region of a whole-frame array (H, W, …)."""
        return image[self.y0 : self.y1, self.x0 : self.x1]


@dataclass(frozen=True, eq=False)
class FrameMaps:
    """Feature maps over ``region`` of one frame (arrays cover the region only).

    Attributes:
        region: where the maps lie in the image.
        bins: (20, h, w) uint8 bin indices of the additive channels (:func:`channel_names`), 0…14, or
            :data:`MISSING_BIN` where a cloud cue has no measurement.
        cues: the cloud cues, ``None`` for an RGB-only frame.
        points_m: (h, w, 3) float32 organised cloud in the camera optical frame, NaN where missing; ``None``
            without depth and intrinsics.
        foreground: (h, w) bool object mask over the region, when known (context features need it).
        frame_foreground: the whole frame's object mask (H, W) that ``foreground`` is cut from: the context
            features' windows reach beyond the region, and read it there, so that a rectangle's features do not
            depend on the region its batch spans.
    """

    region: Region
    bins: NDArray[np.uint8]
    cues: CloudCues | None
    points_m: NDArray[np.float32] | None
    foreground: NDArray[np.bool_] | None = None
    frame_foreground: NDArray[np.bool_] | None = None

    @property
    def surface(self) -> SurfaceMaps | None:
        """Normals and curvature, when the frame has a point cloud."""
        return None if self.cues is None else self.cues.surface


def frame_maps(
    frame: RGBDFrame, region: Region | None = None, foreground: NDArray[np.bool_] | None = None
) -> FrameMaps:
    """Compute every per-pixel map of ``frame`` over ``region`` (default: the whole frame); ``foreground`` is the
    whole frame's object mask, kept (cut to the region) for the context features."""
    shape = frame.shape
    region = Region.whole(shape) if region is None else region
    fg = None if foreground is None else np.ascontiguousarray(region.cut(foreground))
    local = region.padded(_LOCAL_PAD_PX, shape)
    inner = region.slices_in(local)
    bins = np.full((N_CHANNELS, *region.shape), MISSING_BIN, dtype=np.uint8)

    def image_bins() -> None:
        bins[:N_IMAGE_CHANNELS] = filter_maps(local.cut(frame.rgb)).bins[(slice(None), *inner)]

    if frame.depth_m is None:
        image_bins()
        return FrameMaps(region=region, bins=bins, cues=None, points_m=None, foreground=fg, frame_foreground=foreground)
    depth_m = frame.depth_m

    def cloud() -> tuple[CloudCues, NDArray[np.float32] | None]:
        wide = region.padded(_RELIEF_PAD_PX, shape)
        relief = relief_map(wide.cut(depth_m))[region.slices_in(wide)]
        surface = points = None
        if frame.intrinsics is not None:
            local_points = frame.point_cloud_window(local.x0, local.y0, local.x1, local.y1)
            full_surface = surface_maps(local_points)
            surface = SurfaceMaps(normals=full_surface.normals[inner], curvature=full_surface.curvature[inner])
            points = local_points[inner]
        return cloud_cues(relief, surface), points

    # The image filters beside the cloud (:mod:`app.core.parallel`); the cloud's surface fit splits further.
    (cues, points), _ = parallel.run_all([cloud, image_bins])
    bins[N_IMAGE_CHANNELS:] = cues.bins
    return FrameMaps(region=region, bins=bins, cues=cues, points_m=points, foreground=fg, frame_foreground=foreground)
