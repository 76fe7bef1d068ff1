"""The one place where domain errors become HTTP responses ``{"detail": "...", "code": "..."}``."""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.errors import (
    ActivationRefused,
    ApiKeyInvalid,
    ApiKeyMissing,
    DatasetError,
    DatasetPathRefused,
    GraspError,
    InvalidFrameError,
    InvalidRectangleError,
    ModelNotFoundError,
    ModelNotLoaded,
    ModelStoreError,
    NoObjectFound,
    ServiceBusy,
    TimeBudgetExceeded,
    TrainingJobFinished,
    TrainingJobNotFound,
    TrainingJobRunning,
    UploadTooLargeError,
)

logger = logging.getLogger(__name__)

#: Status per error family, most specific first (the first ``isinstance`` match wins).
STATUS_BY_FAMILY: tuple[tuple[type[GraspError], int], ...] = (
    (UploadTooLargeError, 413),
    (InvalidFrameError, 422),
    (InvalidRectangleError, 422),
    (NoObjectFound, 422),
    (DatasetPathRefused, 403),
    (DatasetError, 422),  # a dataset named in a request that cannot be read: the request is at fault
    (TrainingJobRunning, 409),
    (TrainingJobFinished, 409),
    (TrainingJobNotFound, 404),
    (ApiKeyMissing, 401),
    (ApiKeyInvalid, 403),
    (ModelNotLoaded, 503),
    (ServiceBusy, 503),  # with Retry-After
    (TimeBudgetExceeded, 503),  # the budget depends on the load as much as on the request
    (ModelNotFoundError, 404),  # a name or version in the request's path; the service's own model is checked at start
    (ActivationRefused, 409),
    (ModelStoreError, 503),
)


def status_for(error: GraspError) -> int:
    """HTTP status of a domain error; an unlisted family is the server's fault (500)."""
    return next((status for family, status in STATUS_BY_FAMILY if isinstance(error, family)), 500)


async def _grasp_error_handler(_request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, GraspError)  # registered for GraspError only
    fields = getattr(exc, "fields", {})  # e.g. the running job's id beside a 409
    headers = {"Retry-After": str(exc.retry_after_s)} if isinstance(exc, ServiceBusy) else None
    return JSONResponse(
        status_code=status_for(exc), content={"detail": str(exc), "code": exc.code, **fields}, headers=headers
    )


async def _validation_error_handler(_request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)  # registered for RequestValidationError only
    problems = "; ".join(
        f"{'.'.join(str(p) for p in error.get('loc', ()) if p != 'body')}: {error.get('msg', 'invalid')}"
        for error in exc.errors()
    )
    return JSONResponse(status_code=422, content={"detail": problems, "code": "invalid_request"})


#: Codes for the errors the framework raises itself (no route, wrong method), so every error body has a ``code``.
HTTP_CODES = {400: "bad_request", 404: "not_found", 405: "method_not_allowed", 413: "upload_too_large"}


async def _http_error_handler(_request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)  # registered for HTTPException only
    code = HTTP_CODES.get(exc.status_code, "http_error")
    return JSONResponse(
        status_code=exc.status_code, content={"detail": str(exc.detail), "code": code}, headers=exc.headers
    )


class UnexpectedErrorMiddleware:
    """The last line: an exception nothing else handled becomes a JSON 500 ``{"detail", "code": "internal_error"}``
    with its traceback logged, and the connection stays usable (Starlette's own handler re-raises, and the server
    then drops a keep-alive connection, failing the client's next request). Pure ASGI, so it adds nothing per
    request beyond a ``try``."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False

        async def tracking_send(message: Message) -> None:
            nonlocal started
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, receive, tracking_send)
        except Exception:
            logger.exception("unexpected error in %s %s", scope.get("method"), scope.get("path"))  # with the request id
            if started:  # the answer is half sent: nothing better than ending it
                return
            response = JSONResponse(status_code=500, content={"detail": "internal error", "code": "internal_error"})
            await response(scope, receive, send)


def install_error_handlers(app: FastAPI) -> None:
    """Register the domain-error handler, and one that gives request-validation errors the same
    ``{"detail", "code"}`` shape as every other error."""
    app.add_exception_handler(GraspError, _grasp_error_handler)
    app.add_exception_handler(RequestValidationError, _validation_error_handler)
    app.add_exception_handler(StarletteHTTPException, _http_error_handler)
    app.add_middleware(UnexpectedErrorMiddleware)
