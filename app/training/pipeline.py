"""The training job's work from dataset folders to a published version, in named stages, for the command line
(``python -m app.training``) and the ``/train`` worker (:mod:`app.training.worker`) alike."""

from __future__ import annotations

import hashlib
import logging
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from app.datasets.opening import open_dataset
from app.errors import DatasetError
from app.store import ModelStore, StoredModel
from app.training.cross_validation import cross_validate
from app.training.detection_cv import cross_validated_rows, cv_split_for, detection_summary
from app.training.execution_trials import fit_from_trials, needs_recheck, read_all_trials
from app.training.samples import load_samples
from app.training.train import TrainingConfig, selected_per_group, train_model, training_stages

logger = logging.getLogger("app.training")

StageCallback = Callable[[str], None]
#: Which cross-validation a run reports: ``detection`` (top-1 detection on held-out images, the figure the README
#: gives; each fold trains the whole recipe) or ``rectangles`` (the forest's per-rectangle classification, quick).
CvKind = Literal["detection", "rectangles"]
CvSplit = Literal["object", "image", "auto"]


def dataset_digest(root: Path) -> str:
    """sha256 over the relative path and bytes of every file under ``root`` (sorted), to tie a model to its data."""
    digest = hashlib.sha256()
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        digest.update(str(path.relative_to(root)).encode() + b"\0")
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _dataset_entry(path: Path, samples: list) -> dict:
    return {
        "path": str(path.resolve()),
        "kind": samples[0].dataset if samples else "",
        "digest_sha256": dataset_digest(path),
        "images": len(samples),
        "positives": sum(len(s.positives) for s in samples),
        "negatives": sum(len(s.negatives) for s in samples),
        "objects": len({s.object_id for s in samples if s.object_id}),
    }


def job_stages(config: TrainingConfig, *, cv: bool) -> list[str]:
    """Every stage :func:`train_and_publish` reports, in order."""
    return ["reading", *training_stages(config), *(["cross-validation"] if cv else []), "publishing"]


@dataclass(frozen=True)
class TrainingResult:
    """What a run published, its CV (``None`` when skipped; its ``metric`` and ``split`` say which) and how long it
    took (seconds)."""

    published: StoredModel
    cross_validation: dict[str, Any] | None
    train_s: float
    publish_s: float
    total_s: float


def train_and_publish(
    dataset_paths: Sequence[Path],
    config: TrainingConfig,
    *,
    store: Path,
    name: str,
    activate: bool = True,
    development: bool = False,
    cv: CvKind | None = "rectangles",
    cv_split: CvSplit = "image",
    progress: bool = False,
    on_stage: StageCallback | None = None,
    extra_metadata: dict[str, Any] | None = None,
    execution_trials: Sequence[Path] = (),
) -> TrainingResult:
    """Read, train, cross-validate and publish (see ``python -m app.training --help``); ``on_stage`` hears each
    of :func:`job_stages` as it starts. ``cv_split="auto"``: by object when every image names its object, else by
    image. ``execution_trials``: folders of a robot's trials spread over a model's top twenty, on which the
    execution stage is fitted (:mod:`app.training.execution_trials`; none: the model has no such stage). Raises
    :class:`DatasetError` (and other :class:`GraspError`) on bad data."""
    report = on_stage or (lambda _stage: None)
    start = time.perf_counter()
    report("reading")
    samples = load_samples(dataset_paths, locked="exclude" if development else "include")
    if not samples:
        raise DatasetError(f"{', '.join(map(str, dataset_paths))}: no labelled positive rectangle")
    logger.info("read %d images from %s", len(samples), ", ".join(map(str, dataset_paths)))
    by_path = [(path, set(open_dataset(path).sample_ids)) for path in dataset_paths]
    trials = None  # (read before training: a bad folder fails at once)
    if execution_trials:
        trials = read_all_trials(execution_trials, recheck=needs_recheck(config.execution_stage_features))
    model, rows = train_model(samples, config, progress=progress, on_stage=report)
    execution_stage = None
    if trials is not None:
        forest_fingerprint = model.fingerprint()  # (before the stage: the fingerprint the trials' model had)
        stage_features = config.execution_stage_features
        model.execution_ranker, execution_stage = fit_from_trials(trials, forest_fingerprint, stage_features)
        logger.info("execution stage from %d trials: %s", execution_stage["trials"], execution_stage["cv_auc_by_seed"])
    kinds = {k: int(v) for k, v in Counter(rows.kinds.tolist()).items()}
    logger.info("%d rows (%d graspable): %s", len(rows.labels), int(rows.labels.sum()), kinds)
    train_s = time.perf_counter() - start
    logger.info("fitted in %.1f s from reading the files", train_s)
    scores = None
    if cv is not None:
        report("cross-validation")
        cv_start = time.perf_counter()
        split = cv_split_for(samples) if cv_split == "auto" else cv_split
        if cv == "detection":
            outcomes = cross_validated_rows(samples, config, config.cv_folds, split)
            scores = detection_summary(outcomes, config.cv_folds, split)
            shown = f"top-1 {scores['right']}/{scores['images']}"
        else:
            scores = {"metric": "per-rectangle classification", **cross_validate(rows, config, split)}
            shown = str(scores["mean"])
        scores["seconds"] = round(time.perf_counter() - cv_start, 1)
        logger.info("%s-wise %d-fold %s CV: %s (%.0f s)", split, config.cv_folds, cv, shown, scores["seconds"])
    metadata = {
        "datasets": [_dataset_entry(path, [s for s in samples if s.sample_id in ids]) for path, ids in by_path],
        "locked_objects": "excluded" if development else "included",
        "training_rows": {"total": len(rows.labels), "graspable": int(rows.labels.sum()), "by_kind": kinds},
        "config": config.as_dict(),
        "selected_features": model.selected_names,
        "selected_per_group": selected_per_group(model),
        "tree_weights": np.round(model.forest.tree_weights_, 6).tolist(),
        "cross_validation": scores,
        "ranking_study": model.ranking_study,
        **({} if execution_stage is None else {"execution_stage": execution_stage}),
        "train_seconds": round(train_s, 1),
        "model_fingerprint": model.fingerprint(),  # equal for equal models, unlike the artefact's bytes
        **(extra_metadata or {}),
    }
    report("publishing")
    publish_start = time.perf_counter()
    published = ModelStore(store).publish(name, model, metadata, activate=activate)
    publish_s = time.perf_counter() - publish_start
    return TrainingResult(published, scores, train_s, publish_s, time.perf_counter() - start)
