"""Reading the caches of ``cache_models.py``: each fold's model and held-out images, and the inner candidates."""

from __future__ import annotations

import json
import pickle
from collections.abc import Iterator
from pathlib import Path

from app.core.grasp_model import GraspModel


def fold_models(cache: Path) -> Iterator[tuple[int, GraspModel, list[str]]]:
    """Each fold of ``cache``, in order: its number, its trained model and its held-out sample ids."""
    for model_path in sorted(cache.glob("model*.pkl")):
        fold = int(model_path.stem.removeprefix("model"))
        with open(model_path, "rb") as handle:
            model = pickle.load(handle)
        yield fold, model, json.loads((cache / f"fold{fold}.json").read_text())


def outer_and_inner(cache: Path) -> tuple[list[dict], dict[int, tuple[list, float]]]:
    """The captured held-out images (``consensus_capture.py``) and, per fold, the inner out-of-fold candidates its
    ranking study saw with the fold model's blend weight."""
    with open(cache / "outer_candidates.pkl", "rb") as handle:
        images = pickle.load(handle)
    inner = {}
    for fold in sorted({i["fold"] for i in images}):
        with open(cache / f"oof{fold}.pkl", "rb") as handle:
            candidates = pickle.load(handle)
        inner[fold] = (candidates, next(i["first_step_weight"] for i in images if i["fold"] == fold))
    return images, inner
