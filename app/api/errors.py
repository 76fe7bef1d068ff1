"""The one place where domain errors become HTTP responses ``{"detail": "...", "code": "..."}``."""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse

from app.errors import (
    DatasetError,
    GraspError,
    InvalidFrameError,
    InvalidRectangleError,
    ModelNotLoaded,
    ModelStoreError,
    NoObjectFound,
    UploadTooLargeError,
)

#: Status per error family, most specific first (the first ``isinstance`` match wins).
STATUS_BY_FAMILY: tuple[tuple[type[GraspError], int], ...] = (
    (UploadTooLargeError, 413),
    (InvalidFrameError, 422),
    (InvalidRectangleError, 422),
    (NoObjectFound, 422),
    (DatasetError, 400),
    (ModelNotLoaded, 503),
    (ModelStoreError, 503),
)


def status_for(error: GraspError) -> int:
    """HTTP status of a domain error; an unlisted family is the server's fault (500)."""
    return next((status for family, status in STATUS_BY_FAMILY if isinstance(error, family)), 500)


async def _grasp_error_handler(_request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, GraspError)  # registered for GraspError only
    return JSONResponse(status_code=status_for(exc), content={"detail": str(exc), "code": exc.code})


def install_error_handlers(app: FastAPI) -> None:
    """Register the domain-error handler on ``app``."""
    app.add_exception_handler(GraspError, _grasp_error_handler)
