"""Exploration (not a CV run): train and pickle each object-wise CV fold's model, for test-time probes.

    .venv/bin/python reports/studies/refine/cache_models.py SEED CACHE_DIR [CONFIG_JSON]

The Cornell + Jacquard development images (locked objects out; with ``REFINE_EXTRA_DATASETS``, those folders too:
``folders.py``), 5 object-wise folds, the shipped recipe with ``seed`` SEED and the training config's fields in
CONFIG_JSON when given (a JSON object on the command line). Saves ``model{fold}.pkl`` (the fold's trained
:class:`GraspModel`), ``fold{fold}.json`` (the fold's test sample ids) and ``oof{fold}.pkl`` (the inner
out-of-fold candidates its ranking study chose the blend weight and fitted the calibration on), so that
detection-time and calibration variants can be compared on the same models without training again.
"""

from __future__ import annotations

import json
import pickle
import sys
import time
from pathlib import Path

from folders import dataset_folders  # this folder's, on sys.path as the script's own

from app.training import ranking_oof
from app.training.samples import fold_of_samples, load_samples
from app.training.train import TrainingConfig, train_model


def recording_out_of_fold(kept: list) -> object:
    """``ranking_oof.out_of_fold`` that also appends its result to ``kept``."""
    original = ranking_oof.out_of_fold

    def wrapped(*args: object, **kwargs: object) -> object:
        result = original(*args, **kwargs)
        kept.append(result)
        return result

    return wrapped


def main(seed: int, out: Path, overrides: dict) -> None:
    kept: list = []
    ranking_oof.out_of_fold = recording_out_of_fold(kept)
    out.mkdir(parents=True, exist_ok=True)
    samples = load_samples(dataset_folders())
    assignment = fold_of_samples(samples, 5, "object")
    for fold in sorted(set(assignment)):
        if (out / f"model{fold}.pkl").exists():
            continue
        started = time.perf_counter()
        train = [s for s, f in zip(samples, assignment, strict=True) if f != fold]
        test = [s.sample_id for s, f in zip(samples, assignment, strict=True) if f == fold]
        kept.clear()
        model, _ = train_model(train, TrainingConfig(**{**overrides, "seed": seed}))
        with open(out / f"oof{fold}.pkl", "wb") as handle:
            pickle.dump(kept[-1][0], handle)
        with open(out / f"model{fold}.pkl", "wb") as handle:
            pickle.dump(model, handle)
        (out / f"fold{fold}.json").write_text(json.dumps(test))
        print("fold", fold, "trained in", round(time.perf_counter() - started, 1), "s", flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]), Path(sys.argv[2]), json.loads(sys.argv[3]) if len(sys.argv) > 3 else {})
