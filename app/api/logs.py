"""Logging: one JSON object per line (or plain text), each carrying the id of the request it belongs to.

The request id lives in a context variable set by :class:`app.api.telemetry.TelemetryMiddleware`; context
variables follow a request onto the worker threads FastAPI runs it on, so a log line written deep in a detection
still names its request. Uvicorn's own loggers are routed through the same handler, and its access log is replaced
by the middleware's (which knows the request id and the route).
"""

from __future__ import annotations

import json
import logging
import sys
from contextvars import ContextVar
from datetime import UTC, datetime
from typing import Any, Literal

#: The id of the request being answered (``None`` outside a request).
REQUEST_ID: ContextVar[str | None] = ContextVar("request_id", default=None)

#: ``LogRecord`` attributes every record has; anything else on a record came from ``extra=`` and is logged.
_STANDARD = set(logging.LogRecord("", 0, "", 0, "", None, None).__dict__) | {"message", "asctime", "request_id"}


class RequestIdFilter(logging.Filter):
    """Puts the current request's id on every record (``record.request_id``)."""

    def filter(self, record: logging.LogRecord) -> bool:
        record.request_id = REQUEST_ID.get()
        return True


class JsonFormatter(logging.Formatter):
    """``{"time", "level", "logger", "message", "request_id", …extra fields, "traceback"?}`` on one line."""

    def format(self, record: logging.LogRecord) -> str:
        entry: dict[str, Any] = {
            "time": datetime.fromtimestamp(record.created, UTC).isoformat(timespec="milliseconds"),
            "level": record.levelname,
            "logger": record.name,
            "message": record.getMessage(),
            "request_id": getattr(record, "request_id", None),
        }
        entry.update({k: v for k, v in record.__dict__.items() if k not in _STANDARD})
        if record.exc_info:
            entry["traceback"] = self.formatException(record.exc_info)
        return json.dumps(entry, default=str)


TEXT_FORMAT = "%(asctime)s %(levelname)s %(name)s [%(request_id)s] %(message)s"


class _ServiceHandler(logging.StreamHandler):  # type: ignore[type-arg]
    """The handler :func:`configure_logging` installs (a type of its own, so a second call replaces it)."""


def configure_logging(level: str, log_format: Literal["json", "text"]) -> None:
    """Send the root logger's records (and uvicorn's) to stderr in ``log_format`` at ``level``. Handlers others
    put on the root logger (pytest's, an embedding program's) are left in place."""
    handler = _ServiceHandler(sys.stderr)
    handler.addFilter(RequestIdFilter())
    handler.setFormatter(JsonFormatter() if log_format == "json" else logging.Formatter(TEXT_FORMAT))
    root = logging.getLogger()
    for old in [h for h in root.handlers if isinstance(h, _ServiceHandler)]:
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(level)
    for name in ("uvicorn", "uvicorn.error"):
        logger = logging.getLogger(name)
        logger.handlers[:] = []
        logger.propagate = True
        logger.setLevel(level)  # uvicorn set its own (INFO by default), which GRASP_LOG_LEVEL overrides
    # The middleware writes the access log (with the request id and route); uvicorn's would repeat each line.
    logging.getLogger("uvicorn.access").disabled = True
