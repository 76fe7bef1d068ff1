"""Per-request telemetry, as one pure-ASGI middleware: the request id, the access log line and the HTTP metrics.

The request id is the client's ``X-Request-ID`` when it is a sane token (1–128 characters of letters, digits and
``-_.:``), else a new one; it is echoed in the answer's ``X-Request-ID`` and set for the request's log lines
(:data:`app.api.logs.REQUEST_ID`). This middleware is the outermost of the app's own, so even the JSON 500 of an
unexpected error carries the id and is counted.
"""

from __future__ import annotations

import logging
import re
import time
import uuid

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.api.logs import REQUEST_ID
from app.api.metrics import ServiceMetrics

access_log = logging.getLogger("app.access")

REQUEST_ID_HEADER = b"x-request-id"
_SANE_ID = re.compile(rb"[A-Za-z0-9._:\-]{1,128}")
#: The route label of a request no route matches (a 404): one label, not one per path tried.
UNMATCHED = "unmatched"


def request_id(scope: Scope) -> str:
    """The client's id when it is a sane token, else a fresh one (32 hex digits)."""
    for name, value in scope.get("headers", ()):
        if name == REQUEST_ID_HEADER and _SANE_ID.fullmatch(value):
            return value.decode("ascii")
    return uuid.uuid4().hex


def route_template(scope: Scope) -> str:
    """The path template of the route the router chose for the request (``/train/{job_id}``; set in the scope
    as it routes), or :data:`UNMATCHED`."""
    return getattr(scope.get("route"), "path_format", None) or getattr(scope.get("route"), "path", None) or UNMATCHED


class TelemetryMiddleware:
    """Sets the request id, counts and times each request by route template and status, logs one access line."""

    def __init__(self, app: ASGIApp, metrics: ServiceMetrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        rid = request_id(scope)
        token = REQUEST_ID.set(rid)
        start = time.perf_counter()
        status = 500  # what the server answers if the app raises before starting its answer

        async def send_with_id(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
                message["headers"] = [*message.get("headers", ()), (REQUEST_ID_HEADER, rid.encode("ascii"))]
            await send(message)

        self.metrics.in_flight.inc()
        try:
            await self.app(scope, receive, send_with_id)
        finally:
            self.metrics.in_flight.dec()
            seconds = time.perf_counter() - start
            route, method = route_template(scope), scope["method"]
            self.metrics.requests.labels(method=method, route=route, status=str(status)).inc()
            self.metrics.latency.labels(method=method, route=route).observe(seconds)
            access_log.info(
                "%s %s %d %.1f ms",
                method,
                scope["path"],
                status,
                seconds * 1e3,
                extra={"method": method, "path": scope["path"], "route": route, "status": status,
                       "duration_ms": round(seconds * 1e3, 3)},
            )  # fmt: skip
            REQUEST_ID.reset(token)
