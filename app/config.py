"""Service settings: one pydantic-settings class, read from ``GRASP_*`` environment variables."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Everything the service can be configured with; each field is ``GRASP_<NAME>`` in the environment."""

    model_config = SettingsConfigDict(env_prefix="GRASP_", frozen=True)

    model_store_dir: Path = Field(default=Path("model_store"), description="Root of the model store.")
    model_name: str = Field(default="grasp-forest", min_length=1, description="Model to load at start-up.")
    model_version: str = Field(default="latest", min_length=1, description="Version to load, or 'latest'.")
    max_upload_bytes: int = Field(default=32 * 1024 * 1024, gt=0, description="Largest accepted upload.")
    detection_threads: int | None = Field(
        default=None,
        ge=1,
        description="Threads one detection may use (the request's own included); unset = one per available core.",
    )
    log_level: str = Field(default="INFO", description="Python logging level name.")


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings, built once; tests call ``get_settings.cache_clear()`` or override the dep."""
    return Settings()
