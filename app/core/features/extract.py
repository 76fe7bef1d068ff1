"""Full feature vectors for a batch of rectangles: ``extract(frame, rectangles) -> (n, 2110)``.

The layout is fixed by the feature set (:mod:`app.core.features.registry`). Every value is finite: histograms of
strips with no valid sample are zeros, ratio features are kept finite by their epsilon, and the cloud descriptor is
all zeros for an RGB-only frame or a rectangle without enough valid points.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from app.core import parallel
from app.core.features.context import context_features
from app.core.features.fpfh import FPFH_LENGTH, fpfh
from app.core.features.maps import N_IMAGE_CHANNELS, FrameMaps, Region, frame_maps
from app.core.features.registry import DEFAULT_FEATURE_SET, feature_set
from app.core.features.strips import StripSamples, ratio_features, strip_histograms, strip_samples
from app.core.features.symmetry import symmetry_features
from app.core.features.vfh import VFH_LENGTH, vfh
from app.core.foreground import ForegroundConfig, find_foreground
from app.core.rectangles import GraspRectangle, corners_many, rectangles_to_array
from app.core.rgbd import RGBDFrame
from app.errors import NoObjectFound

#: Pixels of context around the rectangles when :func:`extract` computes the maps itself.
REGION_MARGIN_PX = 2


def rectangle_params(rectangles: Sequence[GraspRectangle] | NDArray[np.floating]) -> NDArray[np.float64]:
    """Rectangles as an (n, 5) array ``x, y, angle, opening_px, jaw_px`` (pixels, radians)."""
    if isinstance(rectangles, np.ndarray):
        params = np.asarray(rectangles, dtype=np.float64)
        if params.ndim != 2 or params.shape[1] != 5:
            raise ValueError(f"rectangle parameters must be (n, 5), got shape {params.shape}")
        return params
    return rectangles_to_array(rectangles).reshape(-1, 5)


def maps_for(frame: RGBDFrame, params: NDArray[np.float64]) -> FrameMaps:
    """Feature maps over the region the rectangles (n ≥ 1, 5) cover."""
    return frame_maps(frame, Region.around(corners_many(params), frame.shape, REGION_MARGIN_PX))


def _cloud_descriptor(maps: FrameMaps, samples: StripSamples, kind: str) -> NDArray[np.float64]:
    n = samples.rows.shape[0]
    length = VFH_LENGTH if kind == "vfh" else FPFH_LENGTH
    surface = maps.surface
    if maps.points_m is None or surface is None:
        return np.zeros((n, length))
    # Flat row gathers: ~3x faster than indexing (h, w, 3) arrays with two (n, S) index arrays.
    pixel = samples.rows * maps.region.shape[1] + samples.cols
    points = np.take(maps.points_m.reshape(-1, 3), pixel, axis=0)
    normals = np.take(surface.normals.reshape(-1, 3), pixel, axis=0)
    if kind == "vfh":
        return vfh(points, normals, samples.inside)
    return fpfh(points, normals, samples.inside)


def _foreground_or_nothing(frame: RGBDFrame, config: ForegroundConfig | None) -> NDArray[np.bool_]:
    try:
        return find_foreground(frame, config=config).objects
    except NoObjectFound:
        return np.zeros(frame.shape, dtype=bool)


def extract(
    frame: RGBDFrame,
    rectangles: Sequence[GraspRectangle] | NDArray[np.floating],
    *,
    feature_set_name: str = DEFAULT_FEATURE_SET,
    maps: FrameMaps | None = None,
    foreground: ForegroundConfig | None = None,
    objects: NDArray[np.bool_] | None = None,
) -> NDArray[np.float32]:
    """Feature vectors (n, D) float32 of rectangles in ``frame``, D = the feature set's size (2110 for thesis-v1).

    ``maps`` may be passed when the caller already has them (the search does); otherwise they are computed over
    the rectangles' bounding region. Feature sets with context features use ``maps.foreground``; when the maps lack
    it, ``objects`` (the frame's object mask, :attr:`Foreground.objects`, when the caller has it: training finds each
    frame's once), or else the foreground found here with the cues of ``foreground`` (the default ones when
    ``None``). Deterministic: the same inputs give the same bits.
    """
    layout = feature_set(feature_set_name)
    params = rectangle_params(rectangles)
    n = params.shape[0]
    if n == 0:
        return np.zeros((0, layout.size), dtype=np.float32)
    maps = maps_for(frame, params) if maps is None else maps
    if objects is not None and objects.shape != frame.shape:
        raise ValueError(f"objects mask shape {objects.shape} != frame shape {frame.shape}")
    if layout.context and maps.foreground is None:
        whole = _foreground_or_nothing(frame, foreground) if objects is None else objects
        maps = dataclasses.replace(maps, foreground=maps.region.cut(whole), frame_foreground=whole)
    samples = strip_samples(params, maps.region)

    def strip_blocks() -> list[NDArray[np.floating]]:
        histograms = strip_histograms(maps, params, samples)  # (n, 20, 3, 15)
        ratios = ratio_features(histograms)
        context = [context_features(frame, maps, params, samples)] if layout.context else []
        if layout.symmetry:
            context.append(symmetry_features(histograms, context[0]))
        return [histograms, ratios, *context]

    # The cloud descriptor, about half of the work, beside the rest (:mod:`app.core.parallel`).
    (histograms, ratios, *context), cloud = parallel.run_all(
        [strip_blocks, lambda: [_cloud_descriptor(maps, samples, layout.cloud_descriptor)]]
    )
    blocks = [
        histograms[:, :N_IMAGE_CHANNELS].reshape(n, -1),
        ratios[:, :N_IMAGE_CHANNELS].reshape(n, -1),
        histograms[:, N_IMAGE_CHANNELS:].reshape(n, -1),
        ratios[:, N_IMAGE_CHANNELS:].reshape(n, -1),
        *cloud,
        params[:, 3:5],
        *context,
    ]
    features = np.concatenate([b.astype(np.float32) for b in blocks], axis=1)
    if features.shape[1] != layout.size:
        raise AssertionError(f"feature layout {layout.name} expects {layout.size} values, built {features.shape[1]}")
    return features
