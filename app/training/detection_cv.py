"""Detection accuracy of the whole training recipe on images its models never saw: grouped k-fold CV, and
train-on-these, test-on-those runs (another dataset, or the locked-away objects)."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence

from app.core.detector import DetectorConfig, GraspDetector
from app.core.features.maps import Region
from app.core.grasp_model import GraspModel
from app.datasets.sample import GraspSample
from app.training.canonical_samples import resample_sample
from app.training.outcomes import evaluate_image
from app.training.samples import Split, fold_of_samples
from app.training.train import TrainingConfig, train_model

logger = logging.getLogger(__name__)
#: Makes the detector a fold's model is run with (the detector's defaults unless a study overrides them).
DetectorFactory = Callable[[GraspModel], GraspDetector]


def default_detector(model: GraspModel) -> GraspDetector:
    """The detector as the service runs it."""
    return GraspDetector(model, DetectorConfig())


def rescaled(sample: GraspSample, factor: float) -> GraspSample:
    """The whole frame resized by ``factor`` (labels and intrinsics with it): the same scene seen by a camera
    with ``factor`` times the resolution, or from 1 / ``factor`` times the distance."""
    if factor == 1.0:
        return sample
    return resample_sample(sample, Region.whole(sample.frame.shape), factor)


def train_and_test(
    train: Sequence[GraspSample],
    test: Sequence[GraspSample],
    config: TrainingConfig,
    *,
    detector: DetectorFactory = default_detector,
    top_k: int = 5,
    fold: int = 0,
    test_scales: Sequence[float] = (1.0,),
) -> list[dict]:
    """Train the recipe on ``train``, detect on every ``test`` image at each of ``test_scales`` (the frame resized,
    :func:`rescaled`); one outcome row each, with ``fold`` and ``test_scale``. A synthetic frame
    (:attr:`GraspSample.synthetic`) is never tested: it never counts in a real figure."""
    test = [sample for sample in test if not sample.synthetic]
    start = time.perf_counter()
    model, _ = train_model(list(train), config)
    logger.info("fold %d: trained on %d images in %.0f s", fold, len(train), time.perf_counter() - start)
    run = detector(model)
    return [
        {**evaluate_image(run, rescaled(sample, scale), top_k), "fold": fold, "test_scale": scale}
        for scale in test_scales
        for sample in test
    ]


def cross_validated_rows(
    samples: Sequence[GraspSample],
    config: TrainingConfig,
    folds: int,
    split: Split = "object",
    *,
    detector: DetectorFactory = default_detector,
    top_k: int = 5,
    test_scales: Sequence[float] = (1.0,),
) -> list[dict]:
    """Grouped k-fold CV (:func:`app.training.samples.fold_of_samples`): each fold's model is trained on the other
    folds' images only (the whole recipe, its own nested choices included), then run on the fold's images (at each
    of ``test_scales``), synthetic frames left out of the testing (:func:`train_and_test`)."""
    assignment = fold_of_samples(samples, folds, split)
    rows: list[dict] = []
    for fold in sorted(set(assignment)):
        train = [s for s, f in zip(samples, assignment, strict=True) if f != fold]
        test = [s for s, f in zip(samples, assignment, strict=True) if f == fold]
        rows += train_and_test(train, test, config, detector=detector, top_k=top_k, fold=fold, test_scales=test_scales)
    order = {s.sample_id: i for i, s in enumerate(samples)}
    return sorted(rows, key=lambda r: (r["test_scale"], order[r["sample_id"]]))


#: What :func:`detection_summary` measures, in the words a job's record gives it.
DETECTION_METRIC = (
    "top-1 detection: the share of held-out images whose best grasp matches one of their labelled rectangles "
    "(IoU at least 0.25 and angle within 30 degrees), each fold's model trained on the other folds only"
)


def cv_split_for(samples: Sequence[GraspSample]) -> Split:
    """``object`` when every image names its object (no fold then sees a held-out object), else ``image``."""
    return "object" if samples and all(s.object_id for s in samples) else "image"


def detection_summary(rows: Sequence[dict], folds: int, split: Split) -> dict:
    """The figures of a detection CV's outcome rows (:func:`cross_validated_rows`), overall and per dataset."""
    by_dataset: dict[str, list[dict]] = {}
    for row in rows:
        by_dataset.setdefault(row["dataset"], []).append(row)

    def figures(group: Sequence[dict]) -> dict:
        right = sum(bool(r["correct"]) for r in group)
        return {"images": len(group), "right": right, "top1": round(right / max(len(group), 1), 4)}

    return {
        "metric": DETECTION_METRIC,
        "split": split,
        "folds": folds,
        **figures(rows),
        "per_dataset": {name: figures(group) for name, group in sorted(by_dataset.items())},
    }
