"""The grasp client against the real app (Starlette's TestClient is an httpx-style client) and, for the failure
paths, against ``httpx.MockTransport``: retries with backoff on 503 / 429 / connection errors (honouring
``Retry-After``), none on other 4xx, and typed errors for what cannot be retried or read."""

from __future__ import annotations

import json
import random
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app
from clients.errors import MalformedResponse, NoGraspFound, RequestRejected, ServiceError, ServiceUnavailable
from clients.grasp_client import GraspClient, RetryPolicy
from tests.factories import KINECT

INTRINSICS = (KINECT.fx, KINECT.fy, KINECT.cx, KINECT.cy)
BASE_FROM_CAMERA = np.array([[1, 0, 0, 0.5], [0, -1, 0, 0], [0, 0, -1, 1.2], [0, 0, 0, 1]], dtype=float)


@pytest.fixture(scope="module")
def live(served_store: Path) -> Iterator[TestClient]:
    with TestClient(create_app(Settings(model_store_dir=served_store))) as http:
        yield http


def test_a_grasp_comes_back_typed_with_the_pose_in_both_frames(live: TestClient, served_scene) -> None:
    frame = served_scene.sample.frame
    client = GraspClient("http://testserver", http=live)
    result = client.grasp(frame.rgb, frame.depth_m, INTRINSICS, camera_to_base=BASE_FROM_CAMERA, top_k=3)
    assert (result.best.x, result.best.y) == (result.grasps[0].x, result.grasps[0].y) and len(result.grasps) <= 3
    assert result.best.corners.shape == (4, 2)
    assert result.pose is not None and result.pose_base is not None
    assert result.pose.frame_id == "camera_optical" and result.pose_base.frame_id != "camera_optical"
    camera_point = np.append(result.pose.position_m, 1.0)
    np.testing.assert_allclose(BASE_FROM_CAMERA @ camera_point, np.append(result.pose_base.position_m, 1.0), atol=1e-6)
    assert 0 < result.pose.opening_m < 0.3
    assert result.model == "grasp-forest" and result.request_id
    # The same frame posted by hand: the client's encoding (PNG, .npy metres) loses nothing.
    ys, xs = np.nonzero(served_scene.sample.mask)
    assert xs.min() <= result.best.x <= xs.max() and ys.min() <= result.best.y <= ys.max()


def test_an_excluded_grasp_is_not_answered_again(live: TestClient, served_scene) -> None:
    from app.core.metrics import CORNELL_METRIC

    frame = served_scene.sample.frame
    client = GraspClient("http://testserver", http=live)
    first = client.grasp(frame.rgb, frame.depth_m, INTRINSICS, top_k=3)
    again = client.grasp(frame.rgb, frame.depth_m, INTRINSICS, top_k=3, exclude=[first.best.rectangle])
    # Every grasp now answered is another grasp than the one excluded, by the rectangle metric.
    shown = np.array([g.rectangle for g in again.grasps])
    assert not CORNELL_METRIC.match_matrix(shown, np.array([first.best.rectangle])).any()
    assert again.best.rectangle != first.best.rectangle


def test_health_ready_and_models(live: TestClient) -> None:
    client = GraspClient("http://testserver", http=live)
    assert client.health()["status"] == "ok"
    assert client.ready() is True
    assert client.models()["serving"] == "grasp-forest/v0001"


def test_a_frame_with_nothing_on_it_is_no_grasp_found(live: TestClient) -> None:
    rgb = np.full((120, 160, 3), 128, np.uint8)
    depth = np.full((120, 160), 0.8, np.float32)
    with pytest.raises(NoGraspFound) as raised:
        GraspClient("http://testserver", http=live).grasp(rgb, depth, (131.25, 131.25, 79.5, 59.5))
    assert raised.value.status == 422


def test_training_needs_the_data_roots(live: TestClient) -> None:
    with pytest.raises(RequestRejected) as raised:
        GraspClient("http://testserver", http=live).train(["cornell"])
    assert (raised.value.status, raised.value.code) == (403, "dataset_path_refused")


def _mocked(handler: Callable[[httpx.Request], httpx.Response], **kwargs) -> tuple[GraspClient, list[float]]:
    waits: list[float] = []
    client = GraspClient(
        "http://service",
        http=httpx.Client(transport=httpx.MockTransport(handler)),
        sleep=waits.append,
        rng=random.Random(0),
        **kwargs,
    )
    return client, waits


def _answers(*responses: httpx.Response | Exception) -> tuple[Callable[[httpx.Request], httpx.Response], list]:
    seen: list[httpx.Request] = []
    queue = list(responses)

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(request)
        answer = queue.pop(0)
        if isinstance(answer, Exception):
            raise answer
        return answer

    return handler, seen


HEALTH = httpx.Response(200, json={"status": "ok", "version": "0.1.0"})


def test_503_then_200_is_retried_waiting_at_least_retry_after() -> None:
    handler, seen = _answers(httpx.Response(503, headers={"Retry-After": "2"}, json={"code": "busy"}), HEALTH)
    client, waits = _mocked(handler)
    assert client.health()["status"] == "ok"
    assert len(seen) == 2 and len(waits) == 1 and waits[0] >= 2.0


@pytest.mark.parametrize(
    "failure",
    [
        pytest.param(httpx.ConnectError("refused"), id="connection-refused"),
        pytest.param(httpx.ReadTimeout("slow"), id="timeout"),
        pytest.param(httpx.Response(429, json={"code": "rate"}), id="429"),
        pytest.param(httpx.Response(502, text="bad gateway"), id="502-from-a-proxy"),
    ],
)
def test_transient_failures_are_retried(failure: httpx.Response | Exception) -> None:
    handler, seen = _answers(failure, failure, HEALTH)
    client, waits = _mocked(handler)
    assert client.health()["status"] == "ok"
    assert len(seen) == 3 and len(waits) == 2
    assert all(0 <= w <= RetryPolicy().cap_s for w in waits)


def test_a_service_that_stays_down_is_service_unavailable_after_every_try() -> None:
    handler, seen = _answers(*[httpx.Response(503, json={"code": "busy"})] * 3)
    client, waits = _mocked(handler, retry=RetryPolicy(attempts=3))
    with pytest.raises(ServiceUnavailable) as raised:
        client.health()
    assert raised.value.last_status == 503
    assert len(seen) == 3 and len(waits) == 2  # no wait after the last try


@pytest.mark.parametrize("status", [400, 401, 404, 409, 413, 422])
def test_other_4xx_are_never_retried(status: int) -> None:
    handler, seen = _answers(httpx.Response(status, json={"detail": "no", "code": "invalid_field"}))
    client, waits = _mocked(handler)
    with pytest.raises(RequestRejected) as raised:
        client.health()
    assert (raised.value.status, raised.value.code) == (status, "invalid_field")
    assert len(seen) == 1 and waits == []


def test_a_500_is_a_service_error_not_retried() -> None:
    handler, seen = _answers(httpx.Response(500, json={"detail": "internal error", "code": "internal_error"}))
    client, _ = _mocked(handler)
    with pytest.raises(ServiceError) as raised:
        client.health()
    assert not isinstance(raised.value, RequestRejected) and len(seen) == 1


@pytest.mark.parametrize(
    "body",
    [
        pytest.param(b"{not json", id="not-json"),
        pytest.param(b"[1, 2]", id="a-list"),
        pytest.param(json.dumps({"best": {"x": 1}}).encode(), id="missing-fields"),
    ],
)
def test_a_malformed_answer_is_malformed_response(body: bytes) -> None:
    handler, _ = _answers(httpx.Response(200, content=body, headers={"content-type": "application/json"}))
    client, _ = _mocked(handler)
    with pytest.raises(MalformedResponse):
        client.grasp(np.zeros((8, 8, 3), np.uint8))


def test_a_training_request_is_not_repeated_after_it_may_have_arrived() -> None:
    handler, seen = _answers(httpx.ReadTimeout("slow"))
    client, waits = _mocked(handler)
    with pytest.raises(ServiceUnavailable):
        client.train(["cornell"])
    assert len(seen) == 1 and waits == []


def test_an_api_key_is_sent_and_frames_are_checked_before_sending() -> None:
    handler, seen = _answers(HEALTH)
    client, _ = _mocked(handler, api_key="k")
    client.health()
    assert seen[0].headers["X-API-Key"] == "k"
    with pytest.raises(ValueError, match="uint8"):
        client.grasp(np.zeros((8, 8), np.float32))
    with pytest.raises(ValueError, match="intrinsics"):
        client.grasp(np.zeros((8, 8, 3), np.uint8), intrinsics=(1.0, 2.0))
