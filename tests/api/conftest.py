"""Fixtures the API tests share: a store with a small model trained on synthetic scenes, and a scene to post."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.datasets.synthetic import SyntheticScene
from app.store import ModelStore
from app.training.train import ForestConfig, TrainingConfig, train_model
from tests.factories import make_scene


@pytest.fixture(scope="session")
def served_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A model store holding ``grasp-forest`` v0001, a small forest on six synthetic scenes."""
    samples = [make_scene(seed=700 + k, n_objects=1, sample_id=f"g{k}").sample for k in range(6)]
    model, _ = train_model(samples, TrainingConfig(forest=ForestConfig(n_estimators=8), n_jobs=1))
    root = tmp_path_factory.mktemp("served-store")
    ModelStore(root).publish("grasp-forest", model, {"note": "API tests"})
    return root


@pytest.fixture(scope="session")
def served_scene() -> SyntheticScene:
    """One synthetic scene of one object, to post to the service."""
    return make_scene(seed=710, n_objects=1)
