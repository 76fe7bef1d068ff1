"""The service's Prometheus metrics, defined in one place; ``GET /metrics`` exposes them in the text format.

Each application gets its own registry (two apps in one process, as in the tests, do not share counts). Labels are
bounded: the route is its template (``/models/{name}/{version}``), never the raw path, and a path no route matches
is ``unmatched``. The middleware (:mod:`app.api.telemetry`) and the gate only record; what is read from the
service at scrape time (the model, the training jobs, the queue) comes from collectors.

With several uvicorn workers in one container each worker has its own registry, and a scrape sees one of them:
scale by containers (the compose file runs one worker per replica) rather than by workers.
"""

from __future__ import annotations

from collections import Counter as Tally
from collections.abc import Callable, Iterator
from pathlib import Path

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram
from prometheus_client.core import GaugeMetricFamily, InfoMetricFamily, Metric
from prometheus_client.registry import Collector

from app.api.state import ServiceState
from app.training.jobs import JobState, JobStore

#: Request latency buckets, seconds: fine where detections fall, coarse up to the default time budget (10 s).
LATENCY_BUCKETS_S = (0.005, 0.01, 0.02, 0.03, 0.04, 0.05, 0.075, 0.1, 0.15, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0)
#: Detection stage buckets, seconds (a stage takes from a fraction of a millisecond to tens).
STAGE_BUCKETS_S = (0.0005, 0.001, 0.0025, 0.005, 0.01, 0.02, 0.04, 0.08, 0.16, 0.32, 0.64, 1.28, 5.0)
#: Records at most this many training jobs are counted per scrape (the newest).
JOBS_COUNTED = 10_000


class _ServiceCollector(Collector):
    """What the service holds at scrape time: the loaded model (an info metric) and the training jobs by state."""

    def __init__(self, state: Callable[[], ServiceState], store_root: Path) -> None:
        self._state = state
        self._jobs = JobStore(store_root)

    def collect(self) -> Iterator[Metric]:
        state = self._state()
        model = InfoMetricFamily("grasp_model", "The model serving POST /grasp (empty while none is loaded).")
        if state.model is not None:
            model.add_metric(
                [],
                {
                    "name": state.model.name,
                    "version": state.model.version,
                    "feature_set": state.model.model.feature_set_name,
                },
            )
        yield model
        ready = GaugeMetricFamily("grasp_ready", "1 while a model is loaded and /ready answers 200.")
        ready.add_metric([], 1.0 if state.ready else 0.0)
        yield ready
        by_state = Tally(record.state for record in self._jobs.list(limit=JOBS_COUNTED))
        jobs = GaugeMetricFamily("grasp_training_jobs", "Training jobs in the model store, by state.", labels=["state"])
        for job_state in JobState:
            jobs.add_metric([job_state.value], float(by_state.get(job_state, 0)))
        yield jobs


class ServiceMetrics:
    """The counters, histograms and gauges of one application, in their own registry."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        r = self.registry
        self.requests = Counter(
            "grasp_http_requests", "HTTP requests answered, by route template and status.",
            ["method", "route", "status"], registry=r,
        )  # fmt: skip
        self.latency = Histogram(
            "grasp_http_request_duration_seconds", "Time from a request's arrival to the end of its answer.",
            ["method", "route"], buckets=LATENCY_BUCKETS_S, registry=r,
        )  # fmt: skip
        self.in_flight = Gauge("grasp_http_requests_in_flight", "Requests being answered now.", registry=r)
        self.stage = Histogram(
            "grasp_detection_stage_seconds", "Time of each detection stage (decode, foreground, step1, step2, …).",
            ["stage"], buckets=STAGE_BUCKETS_S, registry=r,
        )  # fmt: skip
        self.rejected = Counter(
            "grasp_requests_rejected", "Requests refused before or during detection, by reason.", ["reason"],
            registry=r,
        )  # fmt: skip
        self.queue_depth = Gauge("grasp_detection_queue_depth", "Requests waiting for a detection slot.", registry=r)
        self.active = Gauge("grasp_detections_active", "Detections running now.", registry=r)

    def watch(
        self, state: Callable[[], ServiceState], store_root: Path, gate_counts: Callable[[], tuple[int, int]]
    ) -> None:
        """Read the service's state, its store's jobs and the gate's (active, waiting) counts at each scrape."""
        self.registry.register(_ServiceCollector(state, store_root))
        self.active.set_function(lambda: gate_counts()[0])
        self.queue_depth.set_function(lambda: gate_counts()[1])

    def observe_stages(self, timings_ms: dict[str, float]) -> None:
        """One observation per stage of a detection (``total`` is the request's, measured by the middleware)."""
        for stage, ms in timings_ms.items():
            if stage != "total":
                self.stage.labels(stage=stage).observe(ms / 1e3)
