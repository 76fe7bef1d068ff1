"""Admission for detections: at most ``GRASP_MAX_CONCURRENCY`` run at once, at most ``GRASP_MAX_QUEUE`` wait for a
slot (first come, first served), and the rest are answered ``503`` with ``Retry-After`` at once.

The gate sits in front of ``POST /grasp`` as ASGI middleware, before the body is read: a queued request holds
neither a worker thread nor its decoded uploads, so a burst cannot exhaust the thread pool that ``/health``,
``/ready`` and ``/metrics`` would otherwise wait behind, nor memory. A waiting request gives up after
``GRASP_QUEUE_TIMEOUT_S`` (also a 503). What a request may do once admitted is bounded by its time budget
(:mod:`app.core.budget`).
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi.responses import JSONResponse
from starlette.types import ASGIApp, Receive, Scope, Send

from app.errors import ServiceBusy

#: The gated routes: (method, path).
GATED = {("POST", "/grasp")}
#: Bounds of the suggested Retry-After, seconds.
RETRY_AFTER_MIN_S, RETRY_AFTER_MAX_S = 1, 60


class DetectionGate:
    """``slots`` detections at once and ``queue`` waiting; counts for the metrics; a running mean of how long a
    detection holds its slot, for the Retry-After a refusal suggests."""

    def __init__(self, slots: int, queue: int, wait_s: float) -> None:
        if slots < 1 or queue < 0 or not wait_s > 0:
            raise ValueError(f"need slots ≥ 1, queue ≥ 0 and wait_s > 0; got {slots}, {queue}, {wait_s}")
        self.slots, self.queue, self.wait_s = slots, queue, wait_s
        self.active = 0
        self.waiting = 0
        self.finished = 0
        self.mean_hold_s = 0.05  # a first guess, replaced by the running mean as detections finish
        self._semaphore: asyncio.Semaphore | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    def _slots(self) -> asyncio.Semaphore:
        # An asyncio primitive belongs to one event loop; the gate is built with the app, before any loop runs
        # (and a test may serve one app from several loops in turn). Counts carry over; a new loop starts idle.
        loop = asyncio.get_running_loop()
        if self._semaphore is None or self._loop is not loop:
            self._semaphore, self._loop = asyncio.Semaphore(self.slots), loop
        return self._semaphore

    def retry_after_s(self) -> int:
        """Seconds until a slot is likely free: the queue ahead, served ``slots`` at a time."""
        estimate = math.ceil((self.waiting + 1) * self.mean_hold_s / self.slots)
        return max(RETRY_AFTER_MIN_S, min(RETRY_AFTER_MAX_S, estimate))

    @asynccontextmanager
    async def slot(self) -> AsyncIterator[None]:
        """Hold a detection slot for the block; raises :class:`ServiceBusy` when the queue is full or the wait
        runs past ``wait_s``."""
        semaphore = self._slots()
        if semaphore.locked() and self.waiting >= self.queue:
            raise ServiceBusy(
                f"all {self.slots} detection slots are busy and {self.waiting} requests wait", self.retry_after_s()
            )
        self.waiting += 1
        try:
            await asyncio.wait_for(semaphore.acquire(), self.wait_s)
        except TimeoutError:
            raise ServiceBusy(f"no detection slot became free within {self.wait_s:g} s", self.retry_after_s()) from None
        finally:
            self.waiting -= 1
        self.active += 1
        start = time.monotonic()
        try:
            yield
        finally:
            self.active -= 1
            self.finished += 1
            semaphore.release()
            self.mean_hold_s = 0.9 * self.mean_hold_s + 0.1 * (time.monotonic() - start)


def busy_response(error: ServiceBusy) -> JSONResponse:
    """The 503 a refused request gets: the error body, and ``Retry-After`` in seconds."""
    return JSONResponse(
        status_code=503,
        content={"detail": str(error), "code": error.code},
        headers={"Retry-After": str(error.retry_after_s)},
    )


class AdmissionMiddleware:
    """Runs the gated routes inside a slot of ``app.state.gate``; passes everything else straight through."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or (scope["method"], scope["path"]) not in GATED:
            await self.app(scope, receive, send)
            return
        gate: DetectionGate = scope["app"].state.gate
        try:
            async with gate.slot():
                await self.app(scope, receive, send)
        except ServiceBusy as busy:
            metrics = getattr(scope["app"].state, "metrics", None)
            if metrics is not None:
                metrics.rejected.labels(reason="busy").inc()
            await busy_response(busy)(scope, receive, send)
