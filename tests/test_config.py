from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError

from app.config import Settings, get_settings
from app.core import parallel
from app.main import create_app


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


def test_detection_threads_reach_the_core(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("GRASP_DETECTION_THREADS", "0")
    with pytest.raises(ValidationError):
        Settings()
    monkeypatch.delenv("GRASP_DETECTION_THREADS")
    try:
        with TestClient(create_app(Settings(model_store_dir=tmp_path, detection_threads=1))):
            assert parallel.threads() == 1
        with TestClient(create_app(Settings(model_store_dir=tmp_path))):
            assert parallel.threads() == parallel.available_cores()
    finally:
        parallel.set_threads(None)


@pytest.mark.parametrize(
    ("value", "roots"),
    [
        pytest.param("/data/cornell", (Path("/data/cornell"),), id="one"),
        pytest.param("/data/a:/data/b", (Path("/data/a"), Path("/data/b")), id="search-path"),
        pytest.param("../shared/data::", (Path("../shared/data"),), id="relative-empty-parts"),
        pytest.param("", (), id="empty-is-none"),
    ],
)
def test_data_roots_from_the_environment(monkeypatch: pytest.MonkeyPatch, value: str, roots: tuple[Path, ...]) -> None:
    monkeypatch.setenv("GRASP_DATA_ROOTS", value)
    assert Settings().data_roots == roots


def test_no_data_roots_and_no_key_by_default() -> None:
    settings = Settings()
    assert settings.data_roots == () and settings.api_key is None and settings.api_key_all is False


@pytest.mark.parametrize(("value", "configured"), [("s3cret", True), ("", False), ("   ", False)])
def test_an_empty_api_key_is_no_key(monkeypatch: pytest.MonkeyPatch, value: str, configured: bool) -> None:
    monkeypatch.setenv("GRASP_API_KEY", value)
    key = Settings().api_key
    assert (key is not None) == configured
    if configured:
        assert key.get_secret_value() == value and value not in repr(Settings())


def test_make_models_collection_settings_name_real_switches_and_turn_them_off(monkeypatch: pytest.MonkeyPatch) -> None:
    """``make model`` collects its tries with the settings adopted after v0009's tries off (``MODEL_COLLECT_ENV``):
    a misspelt name there would be ignored by the service and change the tries, and the model, without a word."""
    makefile = (Path(__file__).resolve().parents[1] / "Makefile").read_text()
    (line,) = [row for row in makefile.splitlines() if row.startswith("MODEL_COLLECT_ENV =")]
    assignments = dict(item.split("=", 1) for item in line.split("=", 1)[1].split())
    adopted_since = {"GRASP_FINGER_VOLUME_VETO", "GRASP_ACROSS_OFFSET_VETO", "GRASP_SPLIT_WHEN_ALL_VETOED"}
    assert adopted_since | {"GRASP_PIECE_CENTRES"} <= set(assignments)
    for name in assignments:
        monkeypatch.delenv(name, raising=False)  # (the defaults, whatever this shell has set)
    for name, value in assignments.items():
        field = name.removeprefix("GRASP_").lower()
        assert name.startswith("GRASP_") and field in Settings.model_fields, name
        assert getattr(Settings(), field) is True and value == "false"  # on by default, off while collecting
        monkeypatch.setenv(name, value)
    collecting = Settings()
    assert not any(getattr(collecting, name.removeprefix("GRASP_").lower()) for name in assignments)
    assert makefile.count("$(MODEL_COLLECT_ENV) GRASP_MODEL_STORE_DIR=") == 2  # both collections of `make model`
