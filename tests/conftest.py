"""Shared fixtures: a clean ``GRASP_*`` environment for every test, and the real data when present."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from app.config import get_settings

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
