"""Typed dependencies, so a route's signature reads as documentation."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from app.api.state import ServiceState
from app.config import Settings, get_settings


def get_service_state(request: Request) -> ServiceState:
    """The state the lifespan put on the application."""
    return request.app.state.service


SettingsDep = Annotated[Settings, Depends(get_settings)]
ServiceStateDep = Annotated[ServiceState, Depends(get_service_state)]
