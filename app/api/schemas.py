"""Request and response bodies of the HTTP API."""

from __future__ import annotations

from pydantic import BaseModel, Field


class HealthResponse(BaseModel):
    """Liveness answer."""

    status: str = Field(examples=["ok"])
    version: str = Field(examples=["0.1.0"])


class ReadyResponse(BaseModel):
    """Readiness answer."""

    ready: bool
    reason: str | None = Field(default=None, examples=["no model in model_store/grasp-forest"])
    model: str | None = Field(default=None, description="Name of the loaded model.", examples=["grasp-forest"])
    model_version: str | None = Field(default=None, examples=["v0001"])
    feature_set: str | None = Field(default=None, examples=["thesis-v1"])


class ErrorResponse(BaseModel):
    """Every 4xx/5xx the service sends on purpose."""

    detail: str = Field(examples=["depth shape (480, 600) != rgb shape (480, 640)"])
    code: str = Field(examples=["frame_shape"])
