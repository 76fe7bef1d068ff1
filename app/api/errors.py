"""The one place where domain errors become HTTP responses ``{"detail": "...", "code": "..."}``."""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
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


async def _validation_error_handler(_request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)  # registered for RequestValidationError only
    problems = "; ".join(
        f"{'.'.join(str(p) for p in error.get('loc', ()) if p != 'body')}: {error.get('msg', 'invalid')}"
        for error in exc.errors()
    )
    return JSONResponse(status_code=422, content={"detail": problems, "code": "invalid_request"})


def install_error_handlers(app: FastAPI) -> None:
    """Register the domain-error handler, and one that gives request-validation errors the same
    ``{"detail", "code"}`` shape as every other error."""
    app.add_exception_handler(GraspError, _grasp_error_handler)
    app.add_exception_handler(RequestValidationError, _validation_error_handler)
