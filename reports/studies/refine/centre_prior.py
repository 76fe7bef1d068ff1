"""Exploration (not a CV run): a prior towards the object's middle in the ranking, nested.

    .venv/bin/python reports/studies/refine/centre_prior.py CACHE_DIR [CACHE_DIR ...]

The variant of ``centre_prior_rule.md``: a candidate's ranking score s becomes s − β (u² + v²), with u and v its
centre's distance from the object's pixel centroid along the object's major and minor axes, in units of √3 σ (1 at
the end of a uniform bar). β is chosen per fold model on its inner out-of-fold candidates (``oof{fold}.pkl``) by mean
reciprocal rank, and the Platt map refitted there on the re-ranked top 5, as ``consensus.py`` chooses its λ; the
outer images are ``outer_candidates.pkl`` (``consensus_capture.py``, which keeps each object's axes). The inner
images' objects are their primary objects under the fold model's own foreground cues, found here once and kept in
``CACHE_DIR/inner_axes{fold}.pkl``. ``served`` (β = 0 with the fold model's own calibration) must repeat the served
detections, which is checked. Images whose labels are a robot's trials are left out of the figures.
"""

from __future__ import annotations

import json
import pickle
import sys
from pathlib import Path

import numpy as np
from consensus import _order  # this folder's, on sys.path as the script's own
from consensus_capture import object_axes
from fold_cache import outer_and_inner
from folders import dataset_folders

from app.core.calibration import fit_calibration
from app.core.detection import ranking_probability, thin
from app.core.detector import DetectorConfig, GraspDetector
from app.core.foreground import find_foreground
from app.training.ranking_oof import CALIBRATION_TOP_K
from app.training.reliability import reliability
from app.training.samples import load_samples

BETAS = (0.0, 0.02, 0.05, 0.1, 0.2)


def off_centre(params: np.ndarray, axes: tuple) -> np.ndarray:
    """u² + v² of each rectangle's centre (see the module docstring)."""
    centroid, directions, variances = axes
    offset = params[:, :2] - centroid
    along = offset @ directions[0] / np.sqrt(3.0 * max(variances[0], 1e-9))
    across = offset @ directions[1] / np.sqrt(3.0 * max(variances[1], 1e-9))
    return along**2 + across**2


def inner_axes(cache: Path, fold: int, inner: list, samples: dict) -> dict:
    path = cache / f"inner_axes{fold}.pkl"
    if path.exists():
        with open(path, "rb") as handle:
            return pickle.load(handle)
    with open(cache / f"model{fold}.pkl", "rb") as handle:
        config = GraspDetector(pickle.load(handle)).foreground_config
    axes = {i.sample_id: object_axes(find_foreground(samples[i.sample_id].frame, config=config).mask) for i in inner}
    with open(path, "wb") as handle:
        pickle.dump(axes, handle)
    return axes


def choose(inner: list, axes: dict, weight: float, betas: tuple[float, ...]) -> tuple[float, object]:
    config = DetectorConfig()
    scored = []
    for image in inner:
        blended = ranking_probability(image.forest, image.first_step, weight)
        scored.append((image, blended, off_centre(image.params, axes[image.sample_id])))
    mrr = {}
    for beta in betas:
        ranks = []
        for image, blended, distance in scored:
            right = np.flatnonzero(image.correct[_order(blended - beta * distance, image.first_step)])
            ranks.append(1.0 / (right[0] + 1) if right.size else 0.0)
        mrr[beta] = float(np.mean(ranks))
    beta = max(betas, key=lambda b: (mrr[b], -b))
    scores, outcomes = [], []
    for image, blended, distance in scored:
        score = blended - beta * distance
        order = _order(score, image.first_step)
        kept = thin(image.params, order, config.nms_distance_px, config.nms_angle_deg, CALIBRATION_TOP_K)
        scores.append(score[kept])
        outcomes.append(image.correct[kept])
    # The Platt map reads scores in [0, 1]; a prior can push them below 0.
    return beta, fit_calibration(np.clip(np.concatenate(scores), 0.0, 1.0), np.concatenate(outcomes), "platt")


def best_grasp(image: dict, beta: float) -> tuple[np.ndarray, float, bool]:
    bests = []
    for found in image["objects"]:
        blended = ranking_probability(found["forest"], found["first_step"], image["first_step_weight"])
        score = blended - beta * off_centre(found["params"], found["axes"])
        top = int(_order(score, found["first_step"])[0])
        bests.append((float(score[top]), found["params"][top], bool(found["correct"][top])))
    chosen = max(range(len(bests)), key=lambda k: (bests[k][0], -k))
    score, params, right = bests[chosen]
    return params, score, right


def evaluate(cache: Path, samples: dict, betas: tuple[float, ...]) -> dict:
    images, inner = outer_and_inner(cache)
    choices = {
        fold: choose(candidates, inner_axes(cache, fold, candidates, samples), weight, betas)
        for fold, (candidates, weight) in inner.items()
    }
    rows, repeated = [], 0
    for image in images:
        if image["trial_labels"]:
            continue
        beta, calibration = choices[image["fold"]]
        params, score, right = best_grasp(image, beta)
        probability = float(calibration(np.clip(score, 0.0, 1.0)))
        if betas == (0.0,):
            repeated += bool(
                np.allclose(params, image["served_best"]) and abs(probability - image["served_probability"]) < 1e-9
            )
        rows.append(
            {"sample_id": image["sample_id"], "dataset": image["dataset"], "correct": right, "probability": probability}
        )
    return {"betas": {f: c[0] for f, c in choices.items()}, "rows": rows, "served_repeated": repeated}


def summary(rows: list[dict]) -> str:
    p = np.clip(np.array([r["probability"] for r in rows]), 1e-6, 1 - 1e-6)
    y = np.array([r["correct"] for r in rows], dtype=float)
    counts = {d: sum(r["correct"] for r in rows if r["dataset"] == d) for d in ("cornell", "jacquard")}
    loss = float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p)))
    return (
        f"{counts} right {int(y.sum())}/{y.size}  ECE {reliability(p.tolist(), y.astype(bool).tolist())['ece']:.4f}"
        f"  log loss {loss:.4f}  Brier {float(np.mean((p - y) ** 2)):.4f}  mean p {p.mean():.3f} / right {y.mean():.3f}"
    )


def main(caches: list[Path]) -> None:
    samples = {s.sample_id: s for s in load_samples(dataset_folders())}
    pooled: dict[str, list[dict]] = {}
    for name, betas in (("served", (0.0,)), ("centre", BETAS)):
        for cache in caches:
            result = evaluate(cache, samples, betas)
            (cache / f"centre_prior_{name}.json").write_text(json.dumps(result["rows"]))
            check = f"  served repeated {result['served_repeated']}/{len(result['rows'])}" if name == "served" else ""
            print(name, cache.name, "beta by fold", result["betas"], summary(result["rows"]) + check, flush=True)
            pooled.setdefault(name, []).extend(result["rows"])
    for name, rows in pooled.items():
        print("pooled", name, summary(rows))


if __name__ == "__main__":
    main([Path(p) for p in sys.argv[1:]])
