"""Exploration (not a CV run): several pipeline seeds' fold models averaged in the ranking (``seed_ensemble_rule.md``).

    .venv/bin/python reports/studies/refine/seed_ensemble.py CACHE_DIR CACHE_DIR [CACHE_DIR ...]

The caches must share their folds (checked). For each fold and each cache's model as the lead, the lead's detector
runs as served on the fold's held-out images, with each candidate's forest probability replaced by the mean of all
the caches' fold models on the same features. Prints top-1 (rectangle metric) per lead and in all, the ECE of the
lead's calibration applied to the averaged score beside it (the calibration was fitted on one model's scores, so it
is shown, not judged), leaving out the images whose labels are a robot's trials.
"""

from __future__ import annotations

import json
import pickle
import sys
from pathlib import Path

import numpy as np
from folders import dataset_folders  # this folder's, on sys.path as the script's own

from app.core.detector import GraspDetector
from app.core.grasp_model import GraspModel
from app.core.metrics import CORNELL_METRIC
from app.core.rectangles import rectangles_to_array
from app.training.reliability import reliability
from app.training.samples import load_samples


class AveragedForests:
    """``lead`` with its ``probability`` the mean of ``members``' (every other attribute the lead's own)."""

    def __init__(self, lead: GraspModel, members: list[GraspModel]) -> None:
        self._lead = lead
        self._members = members

    def __getattr__(self, name: str) -> object:
        return getattr(self._lead, name)

    def probability(self, features: np.ndarray) -> np.ndarray:
        return np.mean([member.probability(features) for member in self._members], axis=0)


def main(caches: list[Path]) -> None:
    samples = {s.sample_id: s for s in load_samples(dataset_folders())}
    folds = sorted(int(p.stem.removeprefix("model")) for p in caches[0].glob("model*.pkl"))
    for fold in folds:
        ids = {json.dumps(sorted(json.loads((c / f"fold{fold}.json").read_text()))) for c in caches}
        assert len(ids) == 1, f"the caches' fold {fold} differ"
    counts: dict[str, dict[str, int]] = {}
    rows: dict[str, list[tuple[float, bool]]] = {}
    for fold in folds:
        models = []
        for cache in caches:
            with open(cache / f"model{fold}.pkl", "rb") as handle:
                models.append(pickle.load(handle))
        for lead, cache in zip(models, caches, strict=True):
            detector = GraspDetector(AveragedForests(lead, models))  # type: ignore[arg-type]
            for sample_id in json.loads((cache / f"fold{fold}.json").read_text()):
                sample = samples[sample_id]
                if sample.trial_labels:
                    continue
                grasp = detector.detect(sample.frame).best
                right = bool(
                    CORNELL_METRIC.match_matrix(grasp.rectangle.as_array(), rectangles_to_array(sample.positives)).any()
                )
                tally = counts.setdefault(cache.name, {"cornell": 0, "jacquard": 0})
                tally[sample.dataset] = tally.get(sample.dataset, 0) + right
                rows.setdefault(cache.name, []).append((grasp.probability, right))
        print("fold", fold, "done", flush=True)
    for name, tally in counts.items():
        p, y = zip(*rows[name], strict=True)
        print("lead", name, tally, "right", sum(y), "of", len(y), f"ECE {reliability(p, y)['ece']:.4f}")
    everything = [r for name in rows for r in rows[name]]
    p, y = zip(*everything, strict=True)
    print("in all: right", sum(y), "of", len(y), f"ECE {reliability(p, y)['ece']:.4f}")


if __name__ == "__main__":
    main([Path(p) for p in sys.argv[1:]])
