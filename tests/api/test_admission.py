"""The detection gate (GRASP_MAX_CONCURRENCY, GRASP_MAX_QUEUE: 503 with Retry-After past them), the time budget
(GRASP_REQUEST_TIMEOUT_S), and /health, /ready and /metrics answering while every detection slot is taken."""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.api.admission import DetectionGate
from app.config import Settings
from app.core.budget import Deadline
from app.errors import ServiceBusy, TimeBudgetExceeded
from app.main import create_app
from tests.api.test_grasp import _files
from tests.factories import make_scene
from tests.waiting import wait_until


def test_a_full_gate_refuses_at_once_with_a_retry_after() -> None:
    async def scenario() -> tuple[int, int]:
        gate = DetectionGate(slots=1, queue=1, wait_s=5.0)
        release = asyncio.Event()

        async def hold() -> None:
            async with gate.slot():
                await release.wait()

        holders = [asyncio.create_task(hold()) for _ in range(2)]  # one runs, one waits
        await asyncio.sleep(0.01)
        assert (gate.active, gate.waiting) == (1, 1)
        with pytest.raises(ServiceBusy) as refused:
            async with gate.slot():
                pass
        release.set()
        await asyncio.gather(*holders)
        return refused.value.retry_after_s, gate.active + gate.waiting

    retry_after_s, left = asyncio.run(scenario())
    assert retry_after_s >= 1
    assert left == 0


def test_a_wait_past_the_queue_timeout_is_refused() -> None:
    async def scenario() -> None:
        gate = DetectionGate(slots=1, queue=5, wait_s=0.05)
        release = asyncio.Event()

        async def hold() -> None:
            async with gate.slot():
                await release.wait()

        holder = asyncio.create_task(hold())
        await asyncio.sleep(0.01)
        with pytest.raises(ServiceBusy, match=r"within 0\.05 s"):
            async with gate.slot():
                pass
        assert gate.waiting == 0
        release.set()
        await holder

    asyncio.run(scenario())


@pytest.mark.parametrize(("slots", "queue", "wait_s"), [(0, 1, 1.0), (1, -1, 1.0), (1, 1, 0.0)])
def test_gate_bounds_are_checked(slots: int, queue: int, wait_s: float) -> None:
    with pytest.raises(ValueError, match="need slots"):
        DetectionGate(slots, queue, wait_s)


def test_a_spent_deadline_names_the_stage() -> None:
    assert not Deadline(None).expired
    spent = Deadline(1e-9)
    with pytest.raises(TimeBudgetExceeded, match="before the first step"):
        spent.check("the first step")
    with pytest.raises(ValueError, match="positive"):
        Deadline(0.0)


@dataclass
class Blocked:
    """A client whose detector waits for ``release`` once it has set ``entered``."""

    client: TestClient
    entered: threading.Event
    release: threading.Event


@contextmanager
def _blocked(store: Path, queue: int) -> Iterator[Blocked]:
    """One detection slot and ``queue`` places; the detector waits for ``release`` once it has set ``entered``."""
    app = create_app(Settings(model_store_dir=store, max_concurrency=1, max_queue=queue))
    with TestClient(app) as client:
        detector = app.state.service.detector
        entered, release = threading.Event(), threading.Event()
        detect = detector.detect

        def waiting_detect(*args, **kwargs):
            entered.set()
            assert release.wait(30)
            return detect(*args, **kwargs)

        detector.detect = waiting_detect
        try:
            yield Blocked(client, entered, release)
        finally:
            release.set()
            detector.detect = detect


@pytest.fixture
def blocked(served_store: Path) -> Iterator[Blocked]:
    with _blocked(served_store, queue=0) as held:
        yield held


def test_past_the_queue_a_grasp_is_a_503_and_health_still_answers(blocked: Blocked, served_scene) -> None:
    with ThreadPoolExecutor(1) as pool:
        first = pool.submit(blocked.client.post, "/grasp", files=_files(served_scene))
        assert blocked.entered.wait(30)
        refused = blocked.client.post("/grasp", files=_files(served_scene))
        assert refused.status_code == 503
        assert refused.json()["code"] == "busy"
        assert int(refused.headers["Retry-After"]) >= 1
        # The slot is held by a detection on a worker thread: these answer on the event loop meanwhile.
        for path in ("/health", "/ready", "/metrics"):
            assert blocked.client.get(path).status_code == 200, path
        assert 'grasp_requests_rejected_total{reason="busy"} 1.0' in blocked.client.get("/metrics").text
        blocked.release.set()
        assert first.result(timeout=60).status_code == 200
    wait_until(lambda: blocked.client.app.state.gate.active == 0, timeout_s=5)
    assert blocked.client.post("/grasp", files=_files(served_scene)).status_code == 200


def test_a_queued_request_runs_when_the_slot_frees(served_store: Path, served_scene) -> None:
    with _blocked(served_store, queue=1) as held, ThreadPoolExecutor(2) as pool:
        first = pool.submit(held.client.post, "/grasp", files=_files(served_scene))
        assert held.entered.wait(30)
        second = pool.submit(held.client.post, "/grasp", files=_files(served_scene))
        wait_until(lambda: held.client.app.state.gate.waiting == 1, timeout_s=10)
        held.release.set()
        assert [first.result(60).status_code, second.result(60).status_code] == [200, 200]


def test_a_detection_past_its_time_budget_is_a_503(served_store: Path, served_scene) -> None:
    with TestClient(create_app(Settings(model_store_dir=served_store, request_timeout_s=1e-6))) as client:
        response = client.post("/grasp", files=_files(served_scene))
        assert response.status_code == 503
        assert response.json()["code"] == "time_budget_exceeded"
        assert 'grasp_requests_rejected_total{reason="time_budget"} 1.0' in client.get("/metrics").text


class _SpentAfterFirstCheck(Deadline):
    """Spent as soon as the primary object's search has begun."""

    def __init__(self) -> None:
        super().__init__(None)
        object.__setattr__(self, "checks", 0)

    def check(self, stage: str) -> None:
        object.__setattr__(self, "checks", self.checks + 1)

    @property
    def expired(self) -> bool:
        return self.checks > 0


def test_a_budget_spent_after_the_primary_object_leaves_the_others_out(served_store: Path) -> None:
    with TestClient(create_app(Settings(model_store_dir=served_store))) as client:
        detector = client.app.state.service.detector
        frame = make_scene(seed=720, n_objects=3).sample.frame
        full = detector.detect(frame, max_objects=3)
        assert len(full.objects) > 1, "the scene should show several objects"
        cut = detector.detect(frame, max_objects=3, deadline=_SpentAfterFirstCheck())
        assert len(cut.objects) == 1
        assert cut.objects[0].best.rectangle == full.objects[0].best.rectangle
