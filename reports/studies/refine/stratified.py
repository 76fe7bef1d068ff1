"""Exploration (not a CV run): the first step's 100 candidates shared out among the searched openings.

    .venv/bin/python reports/studies/refine/stratified.py CACHE_DIR [CACHE_DIR ...]

The first step keeps the best rectangle per (centre cell, angle) whatever its size, then the top 100 by its linear
score, which favours small openings: on large objects (Cornell's cereal boxes, Jacquard's wide views) no candidate
with a labelled opening may reach the forest (``diagnose.py``). Here, with each cached fold model unchanged, the
candidates are chosen as the detector does (``base``) or with a quota per opening: the search runs once per opening
(its jaws together) with ``top_k`` = quota, and the best ``share`` × 100 overall are kept beside them; the forest then
ranks the union as usual. Detection-time only: the models, their blend weights and calibrations are the fold
models' own, trained on the unstratified search. Prints top-1 (rectangle metric) and the best grasp's ECE per cache
and variant, and writes each image's outcome to ``CACHE_DIR/stratified_<variant>.json``. ``REFINE_VARIANTS``
(comma-separated names of ``SHARES``) runs only those.
"""

from __future__ import annotations

import json
import os
import pickle
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from folders import dataset_folders  # this folder's, on sys.path as the script's own

import app.core.detector as detector_module
from app.core.detector import DetectorConfig, GraspDetector
from app.core.metrics import CORNELL_METRIC
from app.core.rectangles import rectangles_to_array
from app.core.search import Candidates, SearchConfig, first_step
from app.training.reliability import reliability
from app.training.samples import load_samples

SHARES: dict[str, float | str | None] = {"base": None, "stratified": 0.0, "half": 0.5, "per_opening": "detector"}
PLAIN = DetectorConfig(search=SearchConfig(per_opening=False))


def stratified_first_step(share: float):
    """``first_step`` with the candidates shared out among the openings (see the module docstring)."""

    def search(maps, scorer, sizes_px, foreground, config, *, dilate=True) -> Candidates:
        openings = np.unique(sizes_px[:, 0])
        overall = round(share * config.top_k)
        quota = int(np.ceil((config.top_k - overall) / openings.size))
        config = replace(config, per_opening=False)
        parts = [first_step(maps, scorer, sizes_px, foreground, config, dilate=dilate)] if overall else []
        parts[:] = [Candidates(p.params[:overall], p.scores[:overall], p.evaluated) for p in parts]
        for opening in openings:
            sizes = sizes_px[sizes_px[:, 0] == opening]
            parts.append(first_step(maps, scorer, sizes, foreground, replace(config, top_k=quota), dilate=dilate))
        params = np.concatenate([p.params for p in parts])
        scores = np.concatenate([p.scores for p in parts])
        _, unique = np.unique(np.round(params, 6), axis=0, return_index=True)
        unique = unique[np.argsort(-scores[unique], kind="stable")][: config.top_k]
        return Candidates(params[unique], scores[unique], parts[0].evaluated)

    return search


def main(caches: list[Path]) -> None:
    samples = {s.sample_id: s for s in load_samples(dataset_folders())}
    totals: dict[str, dict[str, int]] = {}
    wanted = [v for v in os.environ.get("REFINE_VARIANTS", "").split(",") if v] or list(SHARES)
    for name, share in ((v, SHARES[v]) for v in wanted):
        # "per_opening" is the detector's own quota (SearchConfig.per_opening, the default since this study), which
        # should give what "stratified" gives; the others search plainly, as v0006 was trained.
        plain = share is None or share == "detector"
        detector_module.first_step = first_step if plain else stratified_first_step(share)
        config = None if share == "detector" else PLAIN
        for cache in caches:
            counts = totals.setdefault(f"{name} {cache.name}", {"cornell": 0, "jacquard": 0})
            outcomes = []
            for model_path in sorted(cache.glob("model*.pkl")):
                fold = model_path.stem.removeprefix("model")
                with open(model_path, "rb") as handle:
                    detector = GraspDetector(pickle.load(handle), config)
                for sample_id in json.loads((cache / f"fold{fold}.json").read_text()):
                    sample = samples[sample_id]
                    grasp = detector.detect(sample.frame).best
                    best = grasp.rectangle.as_array()
                    right = bool(CORNELL_METRIC.match_matrix(best, rectangles_to_array(sample.positives)).any())
                    counts[sample.dataset] = counts.get(sample.dataset, 0) + right
                    outcomes.append({"sample_id": sample_id, "correct": right, "probability": grasp.probability})
            (cache / f"stratified_{name}.json").write_text(json.dumps(outcomes))
            ece = reliability([o["probability"] for o in outcomes], [o["correct"] for o in outcomes])["ece"]
            print(name, cache.name, counts, f"ECE {ece:.4f}", flush=True)
    print(json.dumps(totals))


if __name__ == "__main__":
    main([Path(p) for p in sys.argv[1:]])
