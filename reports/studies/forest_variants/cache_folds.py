"""Exploration (not a CV run): cache each object-wise CV fold's training rows and its test images' candidates.

    .venv/bin/python reports/studies/forest_variants/cache_folds.py SEED CACHE_DIR

For the Cornell + Jacquard development images (locked objects out), 5 object-wise folds, the shipped recipe with
``seed`` SEED: trains each fold's model, runs its detector on the fold's images, and saves the training rows and,
per test image, the chosen object's candidates with their full feature vectors, first-step scores and correctness
(rectangle metric). ``refit_variants.py`` then refits forest variants on those rows.
"""

from __future__ import annotations

import pickle
import sys
from pathlib import Path

import numpy as np

from app.core.detector import GraspDetector
from app.core.metrics import CORNELL_METRIC
from app.core.rectangles import rectangles_to_array
from app.training.samples import fold_of_samples, load_samples
from app.training.train import TrainingConfig, train_model

DATA = Path("../shared/data")


def main(seed: int, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    samples = load_samples([DATA / "cornell", DATA / "jacquard", DATA / "jacquard-more"])
    assignment = fold_of_samples(samples, 5, "object")
    config = TrainingConfig(seed=seed)
    calls: list[tuple[np.ndarray, np.ndarray]] = []  # each forest call of the detection under way
    for fold in sorted(set(assignment)):
        if (out / f"fold{fold}.pkl").exists():
            continue
        train = [s for s, f in zip(samples, assignment, strict=True) if f != fold]
        test = [s for s, f in zip(samples, assignment, strict=True) if f == fold]
        model, rows = train_model(train, config)
        probability = model.probability

        def recording(features: np.ndarray, probability=probability) -> np.ndarray:
            scores = probability(features)
            calls.append((features.copy(), scores))
            return scores

        model.probability = recording  # type: ignore[method-assign]
        detector = GraspDetector(model)
        tests = []
        for sample in test:
            calls.clear()
            detection, candidates = detector.detect_with_candidates(sample.frame, top_k=5)
            chosen = next(k for k, o in enumerate(detection.objects) if o.grasps == detection.grasps)
            features, forest = calls[chosen]
            truths = rectangles_to_array(sample.positives)
            tests.append(
                {
                    "sample_id": sample.sample_id,
                    "dataset": sample.dataset,
                    "feats": features,
                    "forest": forest,
                    "first": candidates.scores,
                    "params": candidates.params,
                    "correct": CORNELL_METRIC.match_matrix(candidates.params, truths).any(axis=1),
                    "best_ok": bool(CORNELL_METRIC.match_matrix(detection.best.rectangle.as_array(), truths).any()),
                }
            )
        np.save(out / f"X{fold}.npy", rows.features)
        np.save(out / f"y{fold}.npy", rows.labels)
        np.save(out / f"g{fold}.npy", rows.sample_ids)
        summary = {"tests": tests, "cols": model.selected_columns, "weight": model.first_step_weight}
        with open(out / f"fold{fold}.pkl", "wb") as handle:
            pickle.dump(summary, handle)
        print("fold", fold, "cached", flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]), Path(sys.argv[2]))
