from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from app.config import Settings, get_settings


def test_defaults() -> None:
    settings = get_settings()
    assert settings.model_store_dir == Path("model_store")
    assert settings.model_name == "grasp-forest"
    assert settings.model_version == "latest"


def test_environment_overrides(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("GRASP_MODEL_STORE_DIR", str(tmp_path))
    monkeypatch.setenv("GRASP_MODEL_VERSION", "v3")
    get_settings.cache_clear()
    settings = get_settings()
    assert (settings.model_store_dir, settings.model_version) == (tmp_path, "v3")
    assert get_settings() is settings, "cached"


def test_invalid_values_are_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GRASP_MAX_UPLOAD_BYTES", "-1")
    with pytest.raises(ValidationError):
        Settings()
