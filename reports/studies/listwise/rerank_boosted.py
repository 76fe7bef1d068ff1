"""Exploration (not a CV run): gradient-boosted rankers on the forest probe's cached folds.

    .venv/bin/python reports/studies/listwise/rerank_boosted.py SEEDS VARIANTS CACHE_ROOT OUT_DIR

The cache is ``forest_variants/cache_folds.py``'s: each object-wise fold's training rows (all 2120 columns, labels,
image ids) and its test images' 100 first-step candidates with their features and whether each meets the rectangle
metric. Each variant is fitted with 4 seeds on a fold's rows (the fold model's selected columns) and ranks the same
candidates; one JSON of outcomes per variant, seed and fold, shaped as ``refit_variants.py``'s (``w0``: the
variant's score alone; ``blend``: the mean of its within-image rank and the shipped forest's; ``forest``: the shipped
forest alone, refitted here with the same seeds; ``mean``, for the classifiers only: the mean of the two
probabilities, as a detector would blend them). The question: does a
ranker trained on each image's rows as one list (LightGBM's LambdaRank, grouped by image) put a right grasp first
more often than a classifier of single rows (the forest, or LightGBM's binary boosting as the control)? The
hyperparameters were fixed before the first run; ``binary_fast`` was added after it, for the time.
"""

from __future__ import annotations

import json
import pickle
import sys
import time
from pathlib import Path

import lightgbm
import numpy as np
from scipy.stats import rankdata

from app.training.train import TrainingConfig, _forest

SEEDS_PER_VARIANT = 4
COMMON = {
    "n_estimators": 300,
    "learning_rate": 0.05,
    "num_leaves": 31,
    "min_child_samples": 20,
    "colsample_bytree": 0.3,
    "subsample": 0.8,
    "subsample_freq": 1,
    "n_jobs": 2,
    "verbose": -1,
}
VARIANTS: dict[str, dict] = {
    "lambdarank": {"kind": "ranker", "objective": "lambdarank", "lambdarank_truncation_level": 10},
    "xendcg": {"kind": "ranker", "objective": "rank_xendcg"},
    "binary": {"kind": "classifier", "objective": "binary"},
    # A third of the trees at three times the rate: the same fit in a third of the time (added after the first runs,
    # for the training's time budget).
    "binary_fast": {"kind": "classifier", "objective": "binary", "n_estimators": 100, "learning_rate": 0.15},
}


def grouped(labels: np.ndarray, sample_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The row order that puts each image's rows together, and the group sizes in that order."""
    order = np.argsort(sample_ids, kind="stable")
    _, sizes = np.unique(sample_ids[order], return_counts=True)
    return order, sizes


def within_image_rank(scores: np.ndarray) -> np.ndarray:
    """Scores → ranks in (0, 1], 1 the best; ties share their mean rank."""
    return rankdata(scores) / scores.size


def main(seeds: list[int], names: list[str], cache_root: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for seed in seeds:
        cache = cache_root / f"c{seed}"
        for fold in range(5):
            with open(cache / f"fold{fold}.pkl", "rb") as handle:
                cached = pickle.load(handle)
            columns = cached["cols"]
            features = np.load(cache / f"X{fold}.npy", mmap_mode="r")
            labels = np.load(cache / f"y{fold}.npy").astype(int)
            sample_ids = np.load(cache / f"g{fold}.npy")
            order, sizes = grouped(labels, sample_ids)
            rows = np.ascontiguousarray(features[order][:, columns])
            ordered_labels = labels[order]
            forest_scores = {}
            for k in range(SEEDS_PER_VARIANT):
                forest = _forest(TrainingConfig(seed=seed))
                forest.set_params(random_state=seed + 1000 * k)
                forest.fit(rows, ordered_labels)
                positive = int(np.flatnonzero(forest.classes_ == 1)[0])
                for test in cached["tests"]:
                    forest_scores[test["sample_id"], k] = forest.predict_proba(test["feats"][:, columns])[:, positive]
            for name in names:
                variant = dict(VARIANTS[name])
                kind = variant.pop("kind")
                outcomes = []
                for k in range(SEEDS_PER_VARIANT):
                    params = {**COMMON, **variant, "random_state": seed + 1000 * k}
                    started = time.perf_counter()
                    if kind == "ranker":
                        model = lightgbm.LGBMRanker(**params)
                        model.fit(rows, ordered_labels, group=sizes)
                    else:
                        model = lightgbm.LGBMClassifier(**params)
                        model.fit(rows, ordered_labels)
                    fit_s = time.perf_counter() - started
                    for test in cached["tests"]:
                        candidates = test["feats"][:, columns]
                        scores = model.predict(candidates, raw_score=True)
                        forest = forest_scores[test["sample_id"], k]
                        blend = within_image_rank(scores) + within_image_rank(forest)
                        mean = 0.5 * forest + 0.5 * (0.5 * (1.0 + np.tanh(0.5 * scores)))
                        outcome = {
                            "sample_id": test["sample_id"],
                            "dataset": test["dataset"],
                            "forest_seed": k,
                            "fit_s": round(fit_s, 2),
                        }
                        rankings = (("w0", scores), ("blend", blend), ("forest", forest))
                        if kind == "classifier":
                            rankings += (("mean", mean),)
                        for tag, ranking in rankings:
                            best = np.lexsort((-test["first"], -ranking))[0]
                            outcome[tag] = bool(test["correct"][best])
                        outcomes.append(outcome)
                (out / f"{name}_s{seed}_f{fold}.json").write_text(json.dumps(outcomes))
                print(seed, fold, name, flush=True)


if __name__ == "__main__":
    main([int(s) for s in sys.argv[1].split(",")], sys.argv[2].split(","), Path(sys.argv[3]), Path(sys.argv[4]))
