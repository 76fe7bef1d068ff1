"""Exploration (not a CV run): refit forest variants on cached folds and re-rank the same candidates.

    .venv/bin/python reports/studies/forest_variants/refit_variants.py SEEDS VARIANTS CACHE_ROOT OUT_DIR

SEEDS and VARIANTS are comma lists (``0,1,2``, ``base,leaf10``); CACHE_ROOT holds ``c<seed>/`` folders written by
``cache_folds.py``. Each variant's forest is fitted with 4 forest seeds on each fold's rows (its columns: the fold
model's selected ones, less any dropped group) and ranks each test image's candidates, alone (``w0``) or blended
with the first step by the fold model's weight (``w``). One JSON of outcomes per variant, seed and fold. The
candidates stay the fold model's, so only the forest's ranking is compared, not the whole recipe.
"""

from __future__ import annotations

import json
import pickle
import sys
from pathlib import Path

import numpy as np

from app.core.features.registry import feature_groups, feature_set
from app.training.train import TrainingConfig, _forest

FOREST_SEEDS = 4
VARIANTS: dict[str, dict] = {
    "base": {},
    "no_vfh": {"drop": ["vfh"]},
    "leaf10": {"min_samples_leaf": 10},
    "no_weight": {"weighting": "none"},
    "no_vfh_leaf10": {"drop": ["vfh"], "min_samples_leaf": 10},
    "sqrt": {"max_features": "sqrt"},
    "boot": {"bootstrap": True},
    "image_balanced": {"weights": "image"},
    "class_balanced": {"weights": "class"},
}
SETTINGS = ("min_samples_leaf", "weighting", "max_features", "bootstrap")


def row_weights(kind: str | None, labels: np.ndarray, sample_ids: np.ndarray) -> np.ndarray | None:
    """Per-row sample weights: every image's rows summing alike ("image"), or every class's ("class")."""
    if kind is None:
        return None
    keys = sample_ids if kind == "image" else labels
    _, index, counts = np.unique(keys, return_inverse=True, return_counts=True)
    weights = 1.0 / counts[index]
    return weights * len(weights) / weights.sum()


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def main(seeds: list[int], names: list[str], cache_root: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    groups = feature_groups(feature_set("plus-v1").names)
    for seed in seeds:
        cache = cache_root / f"c{seed}"
        for fold in range(5):
            with open(cache / f"fold{fold}.pkl", "rb") as handle:
                cached = pickle.load(handle)
            features = np.load(cache / f"X{fold}.npy", mmap_mode="r")
            labels = np.load(cache / f"y{fold}.npy")
            sample_ids = np.load(cache / f"g{fold}.npy")
            for name in names:
                variant = VARIANTS[name]
                columns = cached["cols"]
                if "drop" in variant:
                    columns = np.setdiff1d(columns, np.concatenate([groups[g] for g in variant["drop"]]))
                rows = np.ascontiguousarray(features[:, columns])
                outcomes = []
                for k in range(FOREST_SEEDS):
                    forest = _forest(TrainingConfig(seed=seed))
                    settings = {a: b for a, b in variant.items() if a in SETTINGS}
                    forest.set_params(random_state=seed + 1000 * k, **settings)
                    forest.fit(rows, labels, sample_weight=row_weights(variant.get("weights"), labels, sample_ids))
                    positive = int(np.flatnonzero(forest.classes_ == 1)[0])
                    for test in cached["tests"]:
                        scores = forest.predict_proba(test["feats"][:, columns])[:, positive]
                        outcome = {"sample_id": test["sample_id"], "dataset": test["dataset"], "forest_seed": k}
                        for weight, tag in ((cached["weight"], "w"), (0.0, "w0")):
                            ranking = (1 - weight) * scores + weight * sigmoid(test["first"])
                            order = np.lexsort((-test["first"], -ranking))
                            outcome[tag] = bool(test["correct"][order[0]])
                        outcomes.append(outcome)
                (out / f"{name}_s{seed}_f{fold}.json").write_text(json.dumps(outcomes))
                print(seed, fold, name, columns.size, flush=True)


if __name__ == "__main__":
    main([int(s) for s in sys.argv[1].split(",")], sys.argv[2].split(","), Path(sys.argv[3]), Path(sys.argv[4]))
