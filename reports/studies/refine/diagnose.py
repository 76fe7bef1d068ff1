"""Exploration (not a CV run): why the fold models' best grasps miss, and whether a local refinement could reach.

    .venv/bin/python reports/studies/refine/diagnose.py [--plain] CACHE_DIR [CACHE_DIR ...]

For each cached fold model (``cache_models.py``) and each of its held-out images: whether the best grasp is right
(rectangle metric), and for each miss the nearest labelled positive (smallest angle difference among those it
overlaps most), the rank of the first right candidate in the model's own order, and whether any rectangle of a small
grid around the best grasp (centre shifted by up to 0.3 opening along and across, angle by up to 15°, opening and
jaw by ×0.8–1.25) would be right: an upper bound for a local refinement, which needs no model to compute.
Writes each held-out image's returned grasps (ranking scores, probabilities, outcomes) to ``CACHE_DIR/held_out.json``
for ``calibrate.py``. The detector's default search (the per-opening quota, since this study), or with ``--plain``
the plain top 100 (``held_out_plain.json``), as the fold models were trained and as v0006 was served before.
"""

from __future__ import annotations

import itertools
import json
import pickle
import sys
from pathlib import Path

import numpy as np
from folders import dataset_folders  # this folder's, on sys.path as the script's own

from app.core.detector import DetectorConfig, GraspDetector
from app.core.metrics import CORNELL_METRIC
from app.core.rectangles import angle_difference, iou_pairs, rectangles_to_array
from app.core.search import SearchConfig
from app.training.samples import load_samples

SHIFTS = (-0.3, 0.0, 0.3)
TURNS_DEG = (-15.0, -7.5, 0.0, 7.5, 15.0)
SCALES = (0.8, 1.0, 1.25)


def neighbourhood(best: np.ndarray) -> np.ndarray:
    """The grid of rectangles around ``best`` (x, y, angle rad, opening px, jaw px)."""
    x, y, angle, opening, jaw = best
    along = np.array([np.cos(angle), np.sin(angle)])
    across = np.array([-np.sin(angle), np.cos(angle)])
    grid = []
    for a, c, turn, so, sj in itertools.product(SHIFTS, SHIFTS, TURNS_DEG, SCALES, SCALES):
        centre = np.array([x, y]) + opening * (a * along + c * across)
        grid.append([centre[0], centre[1], angle + np.radians(turn), opening * so, jaw * sj])
    return np.array(grid)


def main(caches: list[Path], plain: bool) -> None:
    config = DetectorConfig(search=SearchConfig(per_opening=False)) if plain else None
    samples = {s.sample_id: s for s in load_samples(dataset_folders())}
    totals: dict[str, int] = {}
    for cache in caches:
        held_out: list[dict] = []
        for model_path in sorted(cache.glob("model*.pkl")):
            fold = model_path.stem.removeprefix("model")
            with open(model_path, "rb") as handle:
                model = pickle.load(handle)
            detector = GraspDetector(model, config)
            for sample_id in json.loads((cache / f"fold{fold}.json").read_text()):
                sample = samples[sample_id]
                truths = rectangles_to_array(sample.positives)
                detection, candidates = detector.detect_with_candidates(sample.frame, top_k=5)
                best = detection.best.rectangle.as_array()
                right = bool(CORNELL_METRIC.match_matrix(best, truths).any())
                returned = [
                    bool(CORNELL_METRIC.match_matrix(g.rectangle.as_array(), truths).any()) for g in detection.grasps
                ]
                held_out.append(
                    {
                        "sample_id": sample_id,
                        "dataset": sample.dataset,
                        "fold": int(fold),
                        "ranking_score": [g.ranking_score for g in detection.grasps],
                        "probability": [g.probability for g in detection.grasps],
                        "correct": returned,
                    }
                )
                totals["images"] = totals.get("images", 0) + 1
                totals["right"] = totals.get("right", 0) + right
                if right:
                    continue
                forest = np.array([g.forest_probability for g in detection.grasps])
                ok = CORNELL_METRIC.match_matrix(candidates.params, truths).any(axis=1)
                angles = np.degrees(angle_difference(best[2], truths[:, 2]))
                ious = iou_pairs(np.repeat(best[None], len(truths), axis=0), truths)
                nearest = int(np.argmax(ious - 0.001 * angles))
                grid_ok = bool(CORNELL_METRIC.match_matrix(neighbourhood(best), truths).any())
                top5 = returned
                totals["miss_grid_reachable"] = totals.get("miss_grid_reachable", 0) + grid_ok
                totals["miss_any_candidate_right"] = totals.get("miss_any_candidate_right", 0) + bool(ok.any())
                print(
                    f"{cache.name} f{fold} {sample_id:40s} p={detection.best.probability:.2f} "
                    f"nearest: iou={ious[nearest]:.2f} dangle={angles[nearest]:5.1f} "
                    f"open={best[3]:.0f}/{truths[nearest, 3]:.0f} jaw={best[4]:.0f}/{truths[nearest, 4]:.0f} "
                    f"grid={grid_ok} cands_right={int(ok.sum())}/{ok.size} top5={top5} forest={np.round(forest, 2)}",
                    flush=True,
                )
        (cache / ("held_out_plain.json" if plain else "held_out.json")).write_text(json.dumps(held_out))
    print(json.dumps(totals))


if __name__ == "__main__":
    plain = "--plain" in sys.argv[1:]
    main([Path(p) for p in sys.argv[1:] if p != "--plain"], plain)
