"""Exploration (not a CV run): which out-of-fold grasps the calibration should be fitted on.

    .venv/bin/python reports/studies/refine/calibrate.py [--plain] CACHE_DIR [CACHE_DIR ...]

Each cached fold model (``cache_models.py``) fitted its calibration on its ranking study's inner out-of-fold
candidates (``oof{fold}.pkl``): Platt on each image's top 5 after thinning. The ranking, and so every top-1, does not
depend on the calibration, so variants are refitted here on the same inner candidates and applied to the outer
held-out images' returned grasps (``held_out.json`` from ``diagnose.py``; ``--plain``: ``held_out_plain.json``, the
plain search's). Printed per variant, over the caches
given: ECE of the best grasp, ECE of the 5 returned grasps, and the best grasp's Brier score and log loss (proper
scores, less noisy than a binned ECE).
"""

from __future__ import annotations

import json
import pickle
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from app.core.calibration import ProbabilityCalibration, fit_calibration
from app.training.ranking_oof import returned_grasps
from app.training.reliability import reliability

# name -> (grasps per inner image the best grasp's map is fitted on, method, the other grasps' map's (first, last) rank)
VARIANTS: dict[str, tuple[int, str, tuple[int, int] | None]] = {
    "top5 platt (shipped)": (5, "platt", None),
    "top1 platt": (1, "platt", None),
    "top2 platt": (2, "platt", None),
    "top3 platt": (3, "platt", None),
    "top5 isotonic": (5, "isotonic", None),
    "top1 platt, ranks 2-5 own platt": (1, "platt", (2, 5)),
}


def ranked_rows(images: list, weight: float, first: int, last: int) -> tuple[np.ndarray, np.ndarray]:
    """Scores and outcomes of ranks ``first``..``last`` (1-based) of each inner image after thinning."""
    scores, outcomes = [], []
    for image in images:
        s, o = returned_grasps([image], weight, top_k=last)
        scores.append(s[first - 1 :])
        outcomes.append(o[first - 1 :])
    return np.concatenate(scores), np.concatenate(outcomes)


def maps(images: list, weight: float, variant: tuple) -> tuple[Callable, Callable]:
    """The best grasp's map and the other returned grasps' map of one fold under ``variant``."""
    top, method, others = variant
    scores, outcomes = returned_grasps(images, weight, top_k=top)
    best: ProbabilityCalibration = fit_calibration(scores, outcomes, method)
    if others is None:
        return best, best
    rest = fit_calibration(*ranked_rows(images, weight, *others), method)
    return best, rest


def main(caches: list[Path], held_out_name: str) -> None:
    for name, variant in VARIANTS.items():
        best_p, best_y, all_p, all_y, by_cache = [], [], [], [], []
        for cache in caches:
            held = json.loads((cache / held_out_name).read_text())
            cache_p, cache_y = [], []
            for fold_file in sorted(cache.glob("oof*.pkl")):
                fold = int(fold_file.stem.removeprefix("oof"))
                with open(fold_file, "rb") as handle:
                    images = pickle.load(handle)
                with open(cache / f"model{fold}.pkl", "rb") as handle:
                    weight = pickle.load(handle).first_step_weight
                best_map, rest_map = maps(images, weight, variant)
                for image in (h for h in held if h["fold"] == fold):
                    scores = np.array(image["ranking_score"])
                    p = np.concatenate([best_map(scores[:1]), rest_map(scores[1:])])
                    if name.endswith("(shipped)"):
                        assert np.allclose(p, image["probability"], atol=1e-6), (image["sample_id"], p)
                    best_p.append(p[0])
                    best_y.append(image["correct"][0])
                    cache_p.append(p[0])
                    cache_y.append(image["correct"][0])
                    all_p += p.tolist()
                    all_y += image["correct"]
            by_cache.append(reliability(cache_p, cache_y)["ece"])
        p, y = np.array(best_p), np.array(best_y, dtype=float)
        brier = float(np.mean((p - y) ** 2))
        q = np.clip(p, 1e-6, 1 - 1e-6)
        log_loss = float(-np.mean(y * np.log(q) + (1 - y) * np.log(1 - q)))
        print(
            f"{name:34s} best ECE {reliability(best_p, best_y)['ece']:.4f} (by cache {np.round(by_cache, 4).tolist()})"
            f"  returned ECE {reliability(all_p, all_y)['ece']:.4f}  best Brier {brier:.4f}  log loss {log_loss:.4f}"
            f"  mean p {p.mean():.3f} / right {y.mean():.3f} (n={p.size})"
        )


if __name__ == "__main__":
    name = "held_out_plain.json" if "--plain" in sys.argv[1:] else "held_out.json"
    main([Path(p) for p in sys.argv[1:] if p != "--plain"], name)
