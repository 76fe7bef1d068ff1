"""Exploration (not a CV run): keep every candidate the cached fold models rank on their held-out images.

    .venv/bin/python reports/studies/refine/consensus_capture.py CACHE_DIR [CACHE_DIR ...]

For each fold model of a cache (``cache_models.py``), detection as served (the per-opening quota on, the model's
own blend weight) runs on the fold's held-out images, and for every object it searched this keeps the first step's
candidates (frame pixels), their first-step log-odds, the forest's probability of each and whether each is right
(the rectangle metric against the image's positives), and the object's pixel centroid and principal axes
(:func:`object_axes`). Written to ``CACHE_DIR/outer_candidates.pkl`` as a list of
dicts, one per image, so that re-rankings of the same candidates (``consensus.py``) are scored without detecting
again. Nothing is scored or chosen here.
"""

from __future__ import annotations

import json
import pickle
import sys
from pathlib import Path

import numpy as np
from folders import dataset_folders  # this folder's, on sys.path as the script's own

import app.core.detector as detector_module
from app.core.detector import GraspDetector
from app.core.metrics import CORNELL_METRIC
from app.core.rectangles import rectangles_to_array
from app.training.samples import load_samples


def object_axes(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An object mask's pixel centroid (x, y), its principal axes as rows (major first) and their variances (px²)."""
    ys, xs = np.nonzero(mask)
    points = np.stack([xs, ys], axis=1).astype(np.float64)
    variances, vectors = np.linalg.eigh(np.cov(points, rowvar=False))
    return points.mean(axis=0), vectors[:, ::-1].T, variances[::-1]


def capture(cache: Path, samples: dict) -> list[dict]:
    recorded: list[tuple[np.ndarray, np.ndarray]] = []
    original_blend = detector_module.ranking_probability

    def recording_blend(forest: np.ndarray, first_step: np.ndarray, weight: float) -> np.ndarray:
        recorded.append((np.array(forest, dtype=np.float64), np.array(first_step, dtype=np.float64)))
        return original_blend(forest, first_step, weight)

    detector_module.ranking_probability = recording_blend
    images = []
    try:
        for model_path in sorted(cache.glob("model*.pkl")):
            fold = int(model_path.stem.removeprefix("model"))
            with open(model_path, "rb") as handle:
                model = pickle.load(handle)
            detector = GraspDetector(model)
            objects: list[dict] = []
            original_object = detector._detect_object

            def recording_object(*args: object, objects: list = objects, original: object = original_object) -> object:
                found, candidates = original(*args)  # type: ignore[operator]
                forest, first_step = recorded[-1]
                assert np.array_equal(first_step, candidates.scores)
                mask = args[1].for_object(args[2]).mask  # (frame, foreground, label, ...): the object's own pixels
                objects.append(
                    {"params": candidates.params, "first_step": first_step, "forest": forest, "axes": object_axes(mask)}
                )
                return found, candidates

            detector._detect_object = recording_object  # type: ignore[method-assign]
            for sample_id in json.loads((cache / f"fold{fold}.json").read_text()):
                sample = samples[sample_id]
                objects.clear()
                detection = detector.detect(sample.frame)
                truths = rectangles_to_array(sample.positives)
                kept = []
                for found in objects:
                    found["correct"] = CORNELL_METRIC.match_matrix(found["params"], truths).any(axis=1)
                    kept.append(dict(found))
                images.append(
                    {
                        "sample_id": sample_id,
                        "dataset": sample.dataset,
                        "trial_labels": bool(sample.trial_labels),
                        "fold": fold,
                        "first_step_weight": float(model.first_step_weight),
                        "objects": kept,
                        "served_best": detection.best.rectangle.as_array(),
                        "served_probability": float(detection.best.probability),
                    }
                )
            print(cache.name, "fold", fold, "captured", flush=True)
    finally:
        detector_module.ranking_probability = original_blend
    return images


def main(caches: list[Path]) -> None:
    samples = {s.sample_id: s for s in load_samples(dataset_folders())}
    for cache in caches:
        images = capture(cache, samples)
        with open(cache / "outer_candidates.pkl", "wb") as handle:
            pickle.dump(images, handle)


if __name__ == "__main__":
    main([Path(p) for p in sys.argv[1:]])
