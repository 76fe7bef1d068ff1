"""Held-out Cornell top-1 against the number of Cornell training objects (plan:
``reports/studies/refine/learning_curve_plan.md``).

    .venv/bin/python studies/learning_curve.py subsample SEED K   # 5-fold CV, K Cornell objects
    .venv/bin/python studies/learning_curve.py leave-one-out SEED  # one Cornell object out a fold

The Cornell + Jacquard development images (locked objects out), the shipped recipe with ``seed`` SEED, detection as
served. ``subsample`` keeps K of each 5-fold training set's Cornell objects (drawn by a generator seeded by SEED,
the fold and K) and all its Jacquard images; ``leave-one-out`` holds out one Cornell object a fold and trains on every
other image. Each held-out Cornell image's outcome goes to ``learning_curve/{mode}_k{K}_s{SEED}.json``, written after
every fold (under ``reports/studies/refine/``) so that a stopped run resumes where it stopped. Models are not kept.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
from folders import dataset_folders  # studies/folders.py, on sys.path as the script's own folder

from app.core.detector import GraspDetector
from app.core.metrics import CORNELL_METRIC
from app.core.rectangles import rectangles_to_array
from app.datasets.sample import GraspSample
from app.training.samples import fold_of_samples, load_samples
from app.training.train import TrainingConfig, train_model

OUT = Path(__file__).resolve().parents[1] / "reports" / "studies" / "refine" / "learning_curve"
FOLDS = 5
Folds = list[tuple[list[GraspSample], list[GraspSample]]]


def subsampled_folds(samples: list[GraspSample], seed: int, k: int) -> Folds:
    """The 5 object-wise folds as (training, held-out Cornell) pairs, each training set cut to k Cornell objects."""
    assignment = fold_of_samples(samples, FOLDS, "object")
    folds = []
    for fold in range(FOLDS):
        train = [s for s, f in zip(samples, assignment, strict=True) if f != fold]
        objects = sorted({s.object_id for s in train if s.dataset == "cornell"})
        rng = np.random.default_rng([seed, fold, k])
        kept = set(rng.choice(objects, size=k, replace=False)) if k < len(objects) else set(objects)
        train = [s for s in train if s.dataset != "cornell" or s.object_id in kept]
        test = [s for s, f in zip(samples, assignment, strict=True) if f == fold and s.dataset == "cornell"]
        folds.append((train, test))
    return folds


def leave_one_out_folds(samples: list[GraspSample]) -> Folds:
    """One fold per Cornell object: held out alone, every other development image trained on."""
    objects = sorted({s.object_id for s in samples if s.dataset == "cornell"})
    return [
        (
            [s for s in samples if not (s.dataset == "cornell" and s.object_id == held)],
            [s for s in samples if s.dataset == "cornell" and s.object_id == held],
        )
        for held in objects
    ]


def held_out_outcomes(
    train: list[GraspSample], test: list[GraspSample], seed: int, config: TrainingConfig | None = None
) -> list[dict]:
    """Train the shipped recipe (or ``config``) on ``train`` and judge the served best grasp of each ``test``
    image."""
    model, _ = train_model(train, TrainingConfig(seed=seed) if config is None else config)
    detector = GraspDetector(model)
    outcomes = []
    for sample in test:
        grasp = detector.detect(sample.frame).best
        right = CORNELL_METRIC.match_matrix(grasp.rectangle.as_array(), rectangles_to_array(sample.positives)).any()
        outcomes.append(
            {
                "sample_id": sample.sample_id,
                "object_id": sample.object_id,
                "correct": bool(right),
                "probability": grasp.probability,
                "cornell_training_objects": len({s.object_id for s in train if s.dataset == "cornell"}),
            }
        )
    return outcomes


def main(mode: str, seed: int, k: int | None) -> None:
    samples = load_samples(dataset_folders())
    if mode == "subsample":
        assert k is not None, "subsample needs K"
        folds, name = subsampled_folds(samples, seed, k), f"subsample_k{k}_s{seed}"
    elif mode == "leave-one-out":
        folds, name = leave_one_out_folds(samples), f"leave-one-out_k14_s{seed}"
    else:
        raise SystemExit(f"unknown mode {mode!r}: subsample or leave-one-out")
    OUT.mkdir(exist_ok=True)
    path = OUT / f"{name}.json"
    done: dict[str, list[dict]] = json.loads(path.read_text()) if path.exists() else {}
    for index, (train, test) in enumerate(folds):
        if str(index) in done:
            continue
        started = time.perf_counter()
        done[str(index)] = held_out_outcomes(train, test, seed)
        path.write_text(json.dumps(done, indent=1))
        right = sum(o["correct"] for o in done[str(index)])
        print(name, "fold", index, f"{right}/{len(test)}", f"{time.perf_counter() - started:.1f} s", flush=True)
    outcomes = [o for fold in done.values() for o in fold]
    print(name, "total", sum(o["correct"] for o in outcomes), "of", len(outcomes), flush=True)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]) if len(sys.argv) > 3 else None)
