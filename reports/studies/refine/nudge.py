"""Exploration (not a CV run): the cached fold models' detections with the best candidates nudged, against without.

    .venv/bin/python reports/studies/refine/nudge.py CACHE_DIR [CACHE_DIR ...]

Each fold model of a cache (``cache_models.py``) detects its held-out images as served (the per-opening quota on)
with ``DetectorConfig.nudge`` off (``served``) and with the best 3 candidates nudged (``nudge3``,
:mod:`app.core.nudge`; the rule is ``nudge_rule.md``). Prints top-1 (rectangle metric) per dataset and the best
grasp's ECE, log loss and Brier score per cache and variant, pooled over the caches at the end, leaving out the
images whose labels are a robot's trials; writes each image's outcome to ``CACHE_DIR/nudge_<variant>.json``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from fold_cache import fold_models  # this folder's, on sys.path as the script's own
from folders import dataset_folders

from app.core.detector import DetectorConfig, GraspDetector
from app.core.metrics import CORNELL_METRIC
from app.core.nudge import NudgeConfig
from app.core.rectangles import rectangles_to_array
from app.training.reliability import reliability
from app.training.samples import load_samples

VARIANTS = {"served": DetectorConfig(), "nudge3": DetectorConfig(nudge=NudgeConfig(top=3))}


def scores(outcomes: list[dict]) -> str:
    p = np.clip(np.array([o["probability"] for o in outcomes]), 1e-6, 1 - 1e-6)
    y = np.array([o["correct"] for o in outcomes], dtype=float)
    ece = reliability(p.tolist(), y.astype(bool).tolist())["ece"]
    loss = float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p)))
    return (
        f"right {int(y.sum())}/{y.size}  ECE {ece:.4f}  log loss {loss:.4f}  Brier {float(np.mean((p - y) ** 2)):.4f}"
    )


def main(caches: list[Path]) -> None:
    samples = {s.sample_id: s for s in load_samples(dataset_folders())}
    pooled: dict[str, list[dict]] = {}
    for name, config in VARIANTS.items():
        for cache in caches:
            outcomes = []
            for _, model, held_out in fold_models(cache):
                detector = GraspDetector(model, config)
                for sample_id in held_out:
                    sample = samples[sample_id]
                    if sample.trial_labels:
                        continue
                    grasp = detector.detect(sample.frame).best
                    truths = rectangles_to_array(sample.positives)
                    right = bool(CORNELL_METRIC.match_matrix(grasp.rectangle.as_array(), truths).any())
                    outcomes.append(
                        {
                            "sample_id": sample_id,
                            "dataset": sample.dataset,
                            "correct": right,
                            "probability": grasp.probability,
                        }
                    )
            (cache / f"nudge_{name}.json").write_text(json.dumps(outcomes))
            by_dataset = {d: sum(o["correct"] for o in outcomes if o["dataset"] == d) for d in ("cornell", "jacquard")}
            print(name, cache.name, by_dataset, scores(outcomes), flush=True)
            pooled.setdefault(name, []).extend(outcomes)
    for name, outcomes in pooled.items():
        print("pooled", name, scores(outcomes))


if __name__ == "__main__":
    main([Path(p) for p in sys.argv[1:]])
