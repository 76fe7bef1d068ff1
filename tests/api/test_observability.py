"""``GET /metrics`` (Prometheus text that a scraper parses), request ids, and JSON log lines that carry them."""

from __future__ import annotations

import io
import json
import logging
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from prometheus_client.parser import text_string_to_metric_families

from app.api.logs import REQUEST_ID, JsonFormatter, RequestIdFilter, configure_logging
from app.config import Settings
from app.main import create_app
from app.training.jobs import JobRecord, JobState, JobStore
from tests.api.test_grasp import _files


def _samples(text: str) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    """Every sample of a scrape, keyed by (name, sorted labels): parsing it is what a scraper does."""
    return {
        (s.name, tuple(sorted(s.labels.items()))): s.value
        for family in text_string_to_metric_families(text)
        for s in family.samples
    }


def test_metrics_scrape_counts_requests_stages_and_the_model(served_store: Path, served_scene) -> None:
    with TestClient(create_app(Settings(model_store_dir=served_store))) as client:
        assert client.post("/grasp", files=_files(served_scene)).status_code == 200
        assert client.get("/models/grasp-forest/v9999").status_code == 404
        assert client.get("/no/such/path").status_code == 404
        response = client.get("/metrics")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/plain")
    samples = _samples(response.text)
    count = "grasp_http_requests_total"
    assert samples[(count, (("method", "POST"), ("route", "/grasp"), ("status", "200")))] == 1.0
    # Route templates and one label for unmatched paths: the label set stays bounded whatever paths are tried.
    assert samples[(count, (("method", "GET"), ("route", "/models/{name}/{version}"), ("status", "404")))] == 1.0
    assert samples[(count, (("method", "GET"), ("route", "unmatched"), ("status", "404")))] == 1.0
    duration = "grasp_http_request_duration_seconds_count"
    assert samples[(duration, (("method", "POST"), ("route", "/grasp")))] == 1.0
    for stage in ("decode", "foreground", "step1", "step2", "pose"):
        assert samples[("grasp_detection_stage_seconds_count", (("stage", stage),))] == 1.0, stage
    model = next(labels for (name, labels) in samples if name == "grasp_model_info")
    assert dict(model) == {"name": "grasp-forest", "version": "v0001", "feature_set": "plus-v1"}
    assert samples[("grasp_ready", ())] == 1.0
    assert samples[("grasp_http_requests_in_flight", ())] == 1.0  # the scrape itself
    assert samples[("grasp_detection_queue_depth", ())] == 0.0
    assert samples[("grasp_detections_active", ())] == 0.0


def test_training_jobs_are_counted_by_state(tmp_path: Path) -> None:
    jobs = JobStore(tmp_path)
    for state in [JobState.SUCCEEDED, JobState.SUCCEEDED, JobState.FAILED]:
        jobs.write(JobRecord(job_id=jobs.new_id(), name="m", dataset_paths=[], activate=False, state=state))
    with TestClient(create_app(Settings(model_store_dir=tmp_path))) as client:
        samples = _samples(client.get("/metrics").text)
    jobs = {labels: value for (name, labels), value in samples.items() if name == "grasp_training_jobs"}
    by_state = {dict(labels)["state"]: value for labels, value in jobs.items()}
    assert by_state == {"queued": 0.0, "running": 0.0, "succeeded": 2.0, "failed": 1.0, "cancelled": 0.0}
    assert samples[("grasp_ready", ())] == 0.0  # an empty store: no model


@pytest.mark.parametrize(
    ("sent", "echoed"),
    [
        pytest.param({"X-Request-ID": "robot-7:frame-42"}, "robot-7:frame-42", id="the-client's-id"),
        pytest.param({"X-Request-ID": "not a token\t"}, None, id="an-insane-id-is-replaced"),
        pytest.param({"X-Request-ID": "x" * 129}, None, id="too-long-is-replaced"),
        pytest.param({}, None, id="none-sent"),
    ],
)
def test_every_answer_carries_a_request_id(tmp_path: Path, sent: dict[str, str], echoed: str | None) -> None:
    with TestClient(create_app(Settings(model_store_dir=tmp_path))) as client:
        answers = [client.get("/health", headers=sent), client.get("/nowhere", headers=sent)]
    for answer in answers:
        rid = answer.headers["X-Request-ID"]
        if echoed is not None:
            assert rid == echoed
        else:
            assert len(rid) == 32 and int(rid, 16) >= 0


def _record(message: str, **extra: object) -> logging.LogRecord:
    record = logging.LogRecord("app.test", logging.WARNING, __file__, 1, message, None, None)
    record.__dict__.update(extra)
    return record


def test_a_json_log_line_carries_the_request_id_and_extra_fields() -> None:
    token = REQUEST_ID.set("abc123")
    try:
        record = _record("hello %s", status=503)
        record.args = ("world",)
        RequestIdFilter().filter(record)
    finally:
        REQUEST_ID.reset(token)
    line = json.loads(JsonFormatter().format(record))
    assert line["message"] == "hello world"
    assert line["request_id"] == "abc123"
    assert line["status"] == 503
    assert line["level"] == "WARNING"


def test_an_unexpected_error_logs_its_traceback_with_the_request_id(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    stream = io.StringIO()
    monkeypatch.setattr("sys.stderr", stream)
    app = create_app(Settings(model_store_dir=tmp_path, log_format="json"))

    @app.get("/crash")
    def crash() -> None:
        raise RuntimeError("a bug")

    with TestClient(app) as client:
        answer = client.get("/crash", headers={"X-Request-ID": "req-500"})
        assert answer.status_code == 500
        assert answer.headers["X-Request-ID"] == "req-500"
        assert client.get("/health").status_code == 200  # the connection is still usable
    configure_logging("INFO", "text")  # leave the root logger writing to the real stderr
    lines = [json.loads(line) for line in stream.getvalue().splitlines() if line.startswith("{")]
    crashed = [line for line in lines if "traceback" in line]
    assert crashed and crashed[0]["request_id"] == "req-500"
    assert "RuntimeError: a bug" in crashed[0]["traceback"]
    access = [line for line in lines if line["logger"] == "app.access" and line["request_id"] == "req-500"]
    assert access and access[0]["status"] == 500 and access[0]["route"] == "/crash"
