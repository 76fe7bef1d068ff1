"""Shared fixtures: a clean ``GRASP_*`` environment for every test, the real data when present, and a store with a
small model trained on synthetic scenes (with a scene to post) for the API and client tests."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from app.config import get_settings
from app.datasets.synthetic import SyntheticScene
from app.store import ModelStore
from app.training.train import ForestConfig, TrainingConfig, train_model
from tests.factories import make_scene

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(autouse=True)
def _clean_grasp_environment(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    for name in list(os.environ):
        if name.startswith("GRASP_"):
            monkeypatch.delenv(name)
    get_settings.cache_clear()
    yield
    get_settings.cache_clear()


def _shared(subdir: str) -> Path:
    path = SHARED_DATA / subdir
    if not path.is_dir():
        pytest.skip(f"real data not present: {path} (tests on ../shared/data run only where it exists)")
    return path


@pytest.fixture(scope="session")
def cornell_dir() -> Path:
    """``../shared/data/cornell`` (the 70 dev samples); skips when absent."""
    return _shared("cornell")


@pytest.fixture(scope="session")
def jacquard_dir() -> Path:
    """``../shared/data/jacquard`` (3 views of one object); skips when absent."""
    return _shared("jacquard")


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
