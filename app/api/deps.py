"""Typed dependencies, so a route's signature reads as documentation."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from app.api.metrics import ServiceMetrics
from app.api.state import ServiceState
from app.config import Settings, get_settings

# Async although they do not await: FastAPI runs a plain ``def`` dependency on its thread pool, a thread hop per
# dependency per request for an attribute read.


async def get_service_state(request: Request) -> ServiceState:
    """The state the lifespan put on the application."""
    return request.app.state.service


async def get_app_settings(request: Request) -> Settings:
    """The settings the application was built with (``create_app(settings)``), else the process-wide ones."""
    return getattr(request.app.state, "settings", None) or get_settings()


async def get_metrics(request: Request) -> ServiceMetrics:
    """The application's metrics (:mod:`app.api.metrics`)."""
    return request.app.state.metrics


SettingsDep = Annotated[Settings, Depends(get_app_settings)]
ServiceStateDep = Annotated[ServiceState, Depends(get_service_state)]
MetricsDep = Annotated[ServiceMetrics, Depends(get_metrics)]
