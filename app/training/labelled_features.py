"""Feature matrices of a dataset's labelled rectangles: the rows every offline job starts from."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.core.features.extract import extract
from app.core.features.registry import DEFAULT_FEATURE_SET
from app.datasets.sample import GraspSample


@dataclass(frozen=True, eq=False)
class LabelledFeatures:
    """One row per labelled rectangle.

    Attributes:
        features: (n, D) float32 feature vectors.
        labels: (n,) int8, 1 = graspable (``cpos``), 0 = not (``cneg``).
        sample_ids: (n,) the image each row comes from (for image-wise folds).
        object_ids: (n,) the object each image shows, ``""`` when unknown (for object-wise folds).
    """

    features: NDArray[np.float32]
    labels: NDArray[np.int8]
    sample_ids: NDArray[np.str_]
    object_ids: NDArray[np.str_]


def labelled_features(samples: Iterable[GraspSample], feature_set_name: str = DEFAULT_FEATURE_SET) -> LabelledFeatures:
    """Extract features for every positive and negative rectangle of ``samples``."""
    features, labels, sample_ids, object_ids = [], [], [], []
    for sample in samples:
        rectangles = list(sample.positives) + list(sample.negatives)
        if not rectangles:
            continue
        features.append(extract(sample.frame, rectangles, feature_set_name=feature_set_name))
        labels += [1] * len(sample.positives) + [0] * len(sample.negatives)
        sample_ids += [sample.sample_id] * len(rectangles)
        object_ids += [sample.object_id or ""] * len(rectangles)
    if not features:
        raise ValueError("no labelled rectangles in the samples")
    return LabelledFeatures(
        features=np.concatenate(features),
        labels=np.array(labels, dtype=np.int8),
        sample_ids=np.array(sample_ids),
        object_ids=np.array(object_ids),
    )
