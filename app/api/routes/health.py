"""Liveness and readiness."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import JSONResponse

from app import __version__
from app.api.deps import ServiceStateDep
from app.api.schemas import HealthResponse, ReadyResponse

router = APIRouter(tags=["health"])


@router.get("/health", response_model=HealthResponse, summary="Liveness: the process answers")
async def health() -> HealthResponse:
    """Answers at once, whatever the model's state; async, so it never waits for a thread a detection holds."""
    return HealthResponse(status="ok", version=__version__)


@router.get(
    "/ready",
    response_model=ReadyResponse,
    summary="Readiness: a model is loaded",
    responses={503: {"model": ReadyResponse, "description": "No model loaded (the reason says why)"}},
)
async def ready(state: ServiceStateDep) -> ReadyResponse | JSONResponse:
    """200 once a model is loaded; 503 with the reason until then (async, like ``/health``)."""
    if state.model is not None:
        stored = state.model
        return ReadyResponse(
            ready=True, model=stored.name, model_version=stored.version, feature_set=stored.model.feature_set_name
        )
    body = ReadyResponse(ready=False, reason=state.not_ready_reason)
    return JSONResponse(status_code=503, content=body.model_dump())
