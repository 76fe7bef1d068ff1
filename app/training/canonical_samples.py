"""Training frames at the detector's canonical scale, and rescaled copies of them.

A model learns in the canonical frame of :mod:`app.core.scale`: each training sample is cropped and resampled the
way the detector will treat a frame of its kind (:func:`canonical_sample`), labels and mask carried along, before
any rectangle is mined or any feature computed. The object is found by the same automatic foreground the detector
uses (not by a dataset's own mask), so training sees the scale estimate's errors as detection will.
:func:`rescaled_sample` makes copies at other scales, for training that should tolerate a wrong estimate.
"""

from __future__ import annotations

import math

import numpy as np

from app.core.canonical import CanonicalView, canonical_view
from app.core.features.maps import Region
from app.core.foreground import ForegroundConfig, find_foreground
from app.core.rectangles import GraspRectangle, corners_many, rectangles_to_array
from app.core.scale import ScaleConfig, estimate_scale
from app.datasets.sample import GraspSample
from app.errors import NoObjectFound

#: Frame pixels around the labels and the object that a training crop keeps, in canonical pixels.
CROP_MARGIN_PX = 64


def _rectangles(view: CanonicalView, rectangles: tuple[GraspRectangle, ...]) -> tuple[GraspRectangle, ...]:
    if not rectangles:
        return ()
    return tuple(GraspRectangle(*row) for row in view.to_view(rectangles_to_array(rectangles)))


def _crop(sample: GraspSample, object_region: Region | None, factor: float) -> Region:
    """The labels' and the object's bounding box, grown by ``CROP_MARGIN_PX`` canonical pixels."""
    labelled = list(sample.positives) + list(sample.negatives)
    points = corners_many(rectangles_to_array(labelled)).reshape(-1, 2) if labelled else np.zeros((0, 2))
    if object_region is not None:
        box = [[object_region.x0, object_region.y0], [object_region.x1 - 1, object_region.y1 - 1]]
        points = np.vstack([points, box])
    return Region.around(points, sample.frame.shape, margin_px=math.ceil(CROP_MARGIN_PX / factor))


def resample_sample(sample: GraspSample, crop: Region, factor: float) -> GraspSample:
    """``sample`` cropped to ``crop`` and resized by ``factor``, its rectangles and mask carried along."""
    view = canonical_view(sample.frame, crop, factor)
    if view.identity:
        return sample
    positives = _rectangles(view, sample.positives)
    negatives = _rectangles(view, sample.negatives)
    return GraspSample(
        sample_id=sample.sample_id,
        frame=view.frame,
        positives=positives,
        negatives=negatives,
        object_id=sample.object_id,
        mask=None if sample.mask is None else view.mask_to_view(sample.mask),
        skipped_positives=sample.skipped_positives,
        skipped_negatives=sample.skipped_negatives,
        dataset=sample.dataset,
        trial_labels=sample.trial_labels,
        synthetic=sample.synthetic,
    )


def canonical_sample(
    sample: GraspSample, config: ScaleConfig, foreground_config: ForegroundConfig | None = None
) -> GraspSample:
    """``sample`` at the canonical scale of ``config`` (unchanged when it is already there, or when no object is
    found in it: its labels then stay at the frame's own scale); the object is found with ``foreground_config``."""
    try:
        foreground = find_foreground(sample.frame, config=foreground_config)
    except NoObjectFound:
        return sample
    factor = estimate_scale(sample.frame, foreground.mask, config).factor
    if factor == 1.0:
        return sample
    return resample_sample(sample, _crop(sample, foreground.region, factor), factor)


def rescaled_sample(sample: GraspSample, factor: float) -> GraspSample:
    """``sample`` (already canonical) resized by ``factor`` around its labels, for scale augmentation."""
    return resample_sample(sample, _crop(sample, None, factor), factor)
