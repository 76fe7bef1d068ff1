"""The FastAPI application: ``create_app()`` builds it; ``uvicorn --factory app.main:create_app`` serves it."""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from starlette.formparsers import MultiPartParser

from app import __version__
from app.api.admission import AdmissionMiddleware, DetectionGate
from app.api.auth import ApiKeyIfAll
from app.api.errors import install_error_handlers
from app.api.logs import configure_logging
from app.api.memory import keep_freed_heap, limit_heap_arenas, release_unused_heap, trim_when_idle
from app.api.metrics import ServiceMetrics
from app.api.openapi import install_openapi
from app.api.reload import ModelWatcher, load_service_state
from app.api.routes import grasp, health, metrics, models, train
from app.api.state import ServiceState
from app.api.telemetry import TelemetryMiddleware
from app.config import Settings, get_settings
from app.core import parallel
from app.training.jobs import JobStore

logger = logging.getLogger(__name__)


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the application; the model is loaded in the lifespan, never at import."""
    settings = settings or get_settings()
    limit_heap_arenas(settings.heap_arenas)  # here, before any thread of the service's (or its server's) allocates

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        configure_logging(settings.log_level, settings.log_format)
        parallel.set_threads(settings.detection_threads)
        keep_freed_heap(settings.heap_mmap_threshold_mb * 1024 * 1024)
        failed = JobStore(settings.model_store_dir).reconcile()
        if failed:
            logger.warning("training jobs whose worker stopped without a result, now failed: %s", ", ".join(failed))
        app.state.service = load_service_state(settings)
        if not app.state.service.ready:
            logger.warning("service not ready: %s", app.state.service.not_ready_reason)
        watching = None
        if settings.model_version == "latest" and settings.reload_interval_s > 0:
            watching = asyncio.create_task(ModelWatcher(app, settings).run(), name="model-watcher")
        release_unused_heap()  # what loading the model freed (app/api/memory.py)
        # What start-up built (the model, FastAPI, pydantic: ~270k objects) lives as long as the process: keep it
        # out of the cyclic collector's full passes, which otherwise walk it during a request (measured: a full
        # pass 364 ms with it, 0.2 ms frozen).
        gc.freeze()
        gate: DetectionGate = app.state.gate
        tasks = [asyncio.create_task(trim_when_idle(lambda: (gate.finished, gate.active + gate.waiting), 5.0))]
        tasks += [] if watching is None else [watching]
        yield
        for task in tasks:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    app = FastAPI(
        title="Grasp-rectangle service",
        version=__version__,
        description="Oriented grasp rectangles and 7-D gripper poses from one RGB-D frame.",
        lifespan=lifespan,
    )
    # Keep uploads in memory up to the size limit: a 640×480 float TIFF (1.2 MB) went over Starlette's 1 MB spool
    # and through a temporary file on disk on every request.
    MultiPartParser.spool_max_size = max(MultiPartParser.spool_max_size, settings.max_upload_bytes)
    app.state.service = ServiceState(not_ready_reason="starting")
    app.state.settings = settings
    app.state.gate = gate = DetectionGate(settings.max_concurrency, settings.queue_limit, settings.queue_timeout_s)
    app.state.metrics = service_metrics = ServiceMetrics()
    service_metrics.watch(lambda: app.state.service, settings.model_store_dir, lambda: (gate.active, gate.waiting))
    # Middleware added later wraps what was added before: telemetry (request id, access log, metrics) outermost,
    # then the JSON 500 for unexpected errors, then the detection gate.
    app.add_middleware(AdmissionMiddleware)
    install_error_handlers(app)
    app.add_middleware(TelemetryMiddleware, metrics=service_metrics)
    app.include_router(health.router, dependencies=[ApiKeyIfAll])
    app.include_router(metrics.router, dependencies=[ApiKeyIfAll])
    app.include_router(grasp.router, dependencies=[ApiKeyIfAll])
    app.include_router(models.router)  # these two routers' routes say which need the key
    app.include_router(train.router)
    install_openapi(app)
    return app
