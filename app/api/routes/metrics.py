"""``GET /metrics``: the service's Prometheus metrics (:mod:`app.api.metrics`) in the text exposition format."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import Response
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

router = APIRouter(tags=["health"])


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    response_class=Response,
    responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}}, "description": "Prometheus text"}},
)
async def metrics(request: Request) -> Response:
    """Requests by route and status, latency histograms, detection stage times, in-flight requests, the queue,
    the model as an info metric and the training jobs by state. Async: a scrape never waits for a worker thread."""
    return Response(content=generate_latest(request.app.state.metrics.registry), media_type=CONTENT_TYPE_LATEST)
