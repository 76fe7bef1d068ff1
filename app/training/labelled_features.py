"""Feature matrices of a dataset's rectangles: the rows every offline job starts from."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from joblib import Parallel, delayed
from numpy.typing import NDArray
from tqdm import tqdm

from app.core.features.extract import extract
from app.core.features.registry import DEFAULT_FEATURE_SET
from app.core.foreground import ForegroundConfig
from app.datasets.sample import GraspSample
from app.errors import NoObjectFound
from app.training.augment import mirror_sample
from app.training.examples import CandidateSource, ExampleConfig, image_examples
from app.training.foreground_memo import ForegroundMemo


@dataclass(frozen=True, eq=False)
class LabelledFeatures:
    """One row per rectangle.

    Attributes:
        features: (n, D) float32 feature vectors.
        labels: (n,) int8, 1 = graspable, 0 = not.
        sample_ids: (n,) the image each row comes from (for image-wise folds; a mirrored copy keeps its image's id).
        object_ids: (n,) the object each image shows, ``""`` when unknown (for object-wise folds).
        params: (n, 5) the rectangles (x, y, angle, opening_px, jaw_px) in their (possibly mirrored) frame.
        kinds: (n,) where each row comes from (see :data:`app.training.examples.KINDS`), ``"labelled"`` for labels.
        mirrored: (n,) bool, whether the row comes from a mirrored copy of its image.
        rescaled: (n,) bool, whether the row comes from a rescaled copy of its image (scale augmentation).
        trial_labels: (n,) bool, whether its image's labels are partial (:attr:`GraspSample.partial_labels`: a
            robot's trials, or a synthetic engine's): those never set the search's sizes.
        synthetic: (n,) bool, whether its image is a synthetic engine's (:attr:`GraspSample.synthetic`): their
            labels set the sizes only when no labeller's exist (a model trained on synthetic frames alone).
    """

    features: NDArray[np.float32]
    labels: NDArray[np.int8]
    sample_ids: NDArray[np.str_]
    object_ids: NDArray[np.str_]
    params: NDArray[np.float64]
    kinds: NDArray[np.str_]
    mirrored: NDArray[np.bool_]
    rescaled: NDArray[np.bool_]
    trial_labels: NDArray[np.bool_]
    synthetic: NDArray[np.bool_]

    def subset(self, rows: NDArray[np.bool_] | NDArray[np.intp]) -> LabelledFeatures:
        """The rows selected by a mask or index array."""
        return LabelledFeatures(**{name: getattr(self, name)[rows] for name in self.__dataclass_fields__})


def _stack(parts: list[dict[str, NDArray]]) -> LabelledFeatures:
    if not parts:
        raise ValueError("no labelled rectangles in the samples")
    return LabelledFeatures(**{name: np.concatenate([p[name] for p in parts]) for name in parts[0]})


def _rows(
    sample: GraspSample,
    params: NDArray,
    labels: NDArray,
    kinds: NDArray,
    mirrored: bool,
    feature_set_name: str,
    rescaled: bool = False,
    foreground: ForegroundConfig | None = None,
    objects: NDArray[np.bool_] | None = None,
):
    n = len(labels)
    features = extract(sample.frame, params, feature_set_name=feature_set_name, foreground=foreground, objects=objects)
    return {
        "features": features,
        "labels": labels.astype(np.int8),
        "sample_ids": np.full(n, sample.sample_id),
        "object_ids": np.full(n, sample.object_id or ""),
        "params": params,
        "kinds": kinds,
        "mirrored": np.full(n, mirrored),
        "rescaled": np.full(n, rescaled),
        "trial_labels": np.full(n, sample.partial_labels),
        "synthetic": np.full(n, sample.synthetic),
    }


def labelled_features(samples: Iterable[GraspSample], feature_set_name: str = DEFAULT_FEATURE_SET) -> LabelledFeatures:
    """Features of every labelled positive and negative rectangle of ``samples`` (no mining, no mirroring)."""
    parts = []
    for sample in samples:
        rects = list(sample.positives) + list(sample.negatives)
        if not rects:
            continue
        params = np.array([r.as_array() for r in rects])
        labels = np.array([1] * len(sample.positives) + [0] * len(sample.negatives))
        parts.append(_rows(sample, params, labels, np.full(len(rects), "labelled"), False, feature_set_name))
    return _stack(parts)


def training_rows(
    samples: Sequence[GraspSample],
    *,
    seed: int,
    config: ExampleConfig | None = None,
    mirror: bool = True,
    mirror_trials: bool = True,
    candidate_source: CandidateSource | None = None,
    feature_set_name: str = DEFAULT_FEATURE_SET,
    progress: bool = False,
    rescaled: Sequence[bool] | None = None,
    foreground: ForegroundConfig | None = None,
    workers: int | None = None,
    foregrounds: ForegroundMemo | None = None,
) -> LabelledFeatures:
    """Labelled and mined rectangles of every sample and, with ``mirror``, of its mirror image (only for samples
    whose labels are not a robot's trials when ``mirror_trials`` is off), with features; ``rescaled`` marks the
    samples that are rescaled copies of others; ``foreground`` sets the cues of the context features' mask;
    ``foregrounds`` (with the same cues) keeps each frame's foreground from one call to the next, keyed by the
    sample's index and whether it is the mirrored copy, so ``samples`` must be the same list in every call that
    shares it. The candidate source is handed the foreground found (``None`` without ``foregrounds``).

    Deterministic for a ``seed``: each image's draws come from its own generator seeded by (seed, image index),
    so the images are worked on ``workers`` at a time (default: one per core, or the Dask cluster's; the maps,
    the search and OpenCV release the GIL for much of their work) and the rows, stacked in image order, are the
    same as one at a time.
    """
    jobs = [
        (index, copy_index, mirrored)
        for index, sample in enumerate(samples)
        if sample.positives
        for copy_index, mirrored in enumerate(
            (False, True) if mirror and (mirror_trials or not sample.partial_labels) else (False,)
        )
    ]

    def rows_of(job: tuple[int, int, bool]) -> LabelledFeatures:
        index, copy_index, mirrored = job
        copy = mirror_sample(samples[index]) if mirrored else samples[index]
        rng = np.random.default_rng([seed, index, copy_index])
        found, objects = None, None
        if foregrounds is not None:
            try:
                found = foregrounds.find((index, mirrored), copy.frame)
                objects = found.objects
            except NoObjectFound:
                objects = np.zeros(copy.frame.shape, dtype=bool)  # what the context features read without a memo
        candidates = candidate_source(copy, found) if candidate_source is not None else None
        examples = image_examples(copy, rng, config, candidates)
        is_copy = bool(rescaled[index]) if rescaled is not None else False
        return _rows(
            copy,
            examples.params,
            examples.labels,
            examples.kinds,
            mirrored,
            feature_set_name,
            is_copy,
            foreground,
            objects,
        )

    # joblib, so that a Dask backend (app.training.backend) spreads the images over a cluster; here, threads.
    run = Parallel(n_jobs=workers or -1, prefer="threads", return_as="generator")(delayed(rows_of)(j) for j in jobs)
    parts = list(tqdm(run, total=len(jobs), desc="features", unit="copy", disable=not progress))
    return _stack(parts)
