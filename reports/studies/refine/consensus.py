"""Exploration (not a CV run): re-rank the cached fold models' candidates by their neighbours' support, nested.

    .venv/bin/python reports/studies/refine/consensus.py CACHE_DIR [CACHE_DIR ...]

Reads ``CACHE_DIR/outer_candidates.pkl`` (``consensus_capture.py``) and each fold's ``oof{fold}.pkl`` (the inner
out-of-fold candidates its ranking study saw). For each variant of ``VARIANTS`` and each fold model, λ is chosen on
the inner candidates by mean reciprocal rank and the Platt calibration refitted there on the re-ranked top 5 after
thinning (as ``app.training.ranking_oof`` chooses the blend weight and fits the calibration); then the outer
held-out images are re-ranked with that λ and their best grasp scored. ``served`` is the ranking as served (λ = 0
with the fold model's own calibration): it must repeat the served detections, which is checked. The rule that decides
is ``consensus_rule.md``; the variants other than ``consensus`` are for understanding only. Images whose labels are
a robot's trials are left out of the figures (their unlabelled rectangles count as wrong).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fold_cache import outer_and_inner  # this folder's, on sys.path as the script's own

from app.core.calibration import fit_calibration
from app.core.detection import ranking_probability, thin
from app.core.detector import DetectorConfig
from app.core.rectangles import angle_difference
from app.training.ranking_oof import CALIBRATION_TOP_K
from app.training.reliability import reliability

LAMBDAS = (0.0, 0.1, 0.2, 0.3, 0.5, 0.7)


@dataclass(frozen=True)
class Variant:
    """Kernel widths: centre distance in units of the candidate's own opening, angle in degrees, ln opening ratio;
    ``pool``: ``mean`` (Σ K s / (1 + Σ K)) or ``max`` (max K s)."""

    centre: float
    angle_deg: float
    opening: float
    pool: str = "mean"


VARIANTS = {
    "consensus": Variant(0.5, 15.0, 0.3),
    "narrow": Variant(0.25, 7.5, 0.15),
    "wide": Variant(1.0, 30.0, 0.6),
    "max": Variant(0.5, 15.0, 0.3, "max"),
}


def support(params: np.ndarray, score: np.ndarray, variant: Variant) -> np.ndarray:
    """Each candidate's neighbours' scores pooled by the kernel of ``variant`` (itself left out)."""
    x, y, angle, opening = params[:, 0], params[:, 1], params[:, 2], params[:, 3]
    d = np.hypot(x[None, :] - x[:, None], y[None, :] - y[:, None]) / opening[:, None]
    a = np.degrees(angle_difference(angle[:, None], angle[None, :]))
    r = np.abs(np.log(opening[None, :] / opening[:, None]))
    kernel = np.exp(-0.5 * ((d / variant.centre) ** 2 + (a / variant.angle_deg) ** 2 + (r / variant.opening) ** 2))
    np.fill_diagonal(kernel, 0.0)
    if variant.pool == "max":
        return (kernel * score[None, :]).max(axis=1)
    return kernel @ score / (1.0 + kernel.sum(axis=1))


def reranked(params: np.ndarray, blended: np.ndarray, lam: float, variant: Variant | None) -> np.ndarray:
    if lam == 0.0 or variant is None:
        return blended
    return (1.0 - lam) * blended + lam * support(params, blended, variant)


def _order(score: np.ndarray, first_step: np.ndarray) -> np.ndarray:
    return np.lexsort((-first_step, -score))  # ties to the first step's order, as the detector breaks them


def choose(inner: Sequence, weight: float, variant: Variant | None) -> tuple[float, object, dict]:
    """λ by inner mean reciprocal rank (ties to the smaller) and the Platt map refitted on the re-ranked top 5."""
    config = DetectorConfig()
    mrr = {}
    lambdas = LAMBDAS if variant is not None else (0.0,)
    for lam in lambdas:
        ranks = []
        for image in inner:
            score = reranked(image.params, ranking_probability(image.forest, image.first_step, weight), lam, variant)
            right = np.flatnonzero(image.correct[_order(score, image.first_step)])
            ranks.append(1.0 / (right[0] + 1) if right.size else 0.0)
        mrr[lam] = float(np.mean(ranks))
    lam = max(lambdas, key=lambda v: (mrr[v], -v))
    scores, outcomes = [], []
    for image in inner:
        score = reranked(image.params, ranking_probability(image.forest, image.first_step, weight), lam, variant)
        kept = thin(
            image.params,
            _order(score, image.first_step),
            config.nms_distance_px,
            config.nms_angle_deg,
            CALIBRATION_TOP_K,
        )
        scores.append(score[kept])
        outcomes.append(image.correct[kept])
    return lam, fit_calibration(np.concatenate(scores), np.concatenate(outcomes), "platt"), mrr


def best_grasp(image: dict, lam: float, variant: Variant | None) -> tuple[np.ndarray, float, bool]:
    """The outer image's best grasp under the re-ranking: each object's best, then the object whose best scores
    highest (ties to the first object), as the detector chooses."""
    bests = []
    for found in image["objects"]:
        blended = ranking_probability(found["forest"], found["first_step"], image["first_step_weight"])
        score = reranked(found["params"], blended, lam, variant)
        top = int(_order(score, found["first_step"])[0])
        bests.append((float(score[top]), found["params"][top], bool(found["correct"][top])))
    chosen = max(range(len(bests)), key=lambda k: (bests[k][0], -k))
    score, params, right = bests[chosen]
    return params, score, right


def evaluate(cache: Path, name: str, variant: Variant | None) -> dict:
    images, inner = outer_and_inner(cache)
    choices = {fold: choose(candidates, weight, variant) for fold, (candidates, weight) in inner.items()}
    counts: dict[str, int] = {}
    probabilities, outcomes, served_repeated = [], [], 0
    for image in images:
        if image["trial_labels"]:
            continue
        lam, calibration, _ = choices[image["fold"]]
        params, score, right = best_grasp(image, lam, variant)
        probability = float(calibration(score))
        if variant is None:
            same = np.allclose(params, image["served_best"]) and abs(probability - image["served_probability"]) < 1e-9
            served_repeated += same
        counts[image["dataset"]] = counts.get(image["dataset"], 0) + right
        probabilities.append(probability)
        outcomes.append(right)
    p = np.clip(np.array(probabilities), 1e-6, 1 - 1e-6)
    y = np.array(outcomes, dtype=float)
    result = {
        "cache": cache.name,
        "variant": name,
        "lambda_by_fold": {f: c[0] for f, c in choices.items()},
        "right": counts,
        "total": int(y.sum()),
        "images": int(y.size),
        "ece": round(reliability(p.tolist(), y.astype(bool).tolist())["ece"], 4),
        "log_loss": round(float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p))), 4),
        "brier": round(float(np.mean((p - y) ** 2)), 4),
        "mean_p": round(float(p.mean()), 3),
        "rate": round(float(y.mean()), 3),
        "outcomes": [bool(o) for o in outcomes],
        "probabilities": [float(v) for v in p],
    }
    if variant is None:
        result["served_repeated"] = f"{served_repeated}/{int(y.size)}"
    return result


def main(caches: list[Path]) -> None:
    pooled: dict[str, dict] = {}
    for name, variant in [("served", None), *VARIANTS.items()]:
        for cache in caches:
            result = evaluate(cache, name, variant)
            shown = {k: v for k, v in result.items() if k not in ("outcomes", "probabilities")}
            print(json.dumps(shown), flush=True)
            group = pooled.setdefault(name, {"outcomes": [], "probabilities": []})
            group["outcomes"] += result["outcomes"]
            group["probabilities"] += result["probabilities"]
    for name, group in pooled.items():
        p = np.array(group["probabilities"])
        y = np.array(group["outcomes"], dtype=float)
        print(
            f"pooled {name:10s} right {int(y.sum())}/{y.size}"
            f"  ECE {reliability(p.tolist(), y.astype(bool).tolist())['ece']:.4f}"
            f"  log loss {float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p))):.4f}"
            f"  Brier {float(np.mean((p - y) ** 2)):.4f}  mean p {p.mean():.3f} / right {y.mean():.3f}"
        )


if __name__ == "__main__":
    main([Path(p) for p in sys.argv[1:]])
