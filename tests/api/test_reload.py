"""Following the store's ``latest`` pointer: in-process, and two replicas on one store under load."""

from __future__ import annotations

import concurrent.futures
import os
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app
from app.store import ARTEFACT, ModelStore
from app.training.train import ForestConfig, TrainingConfig, train_model
from tests.factories import make_scene
from tests.waiting import wait_until


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A store with one small trained model, v0001 (copied per test)."""
    samples = [make_scene(seed=800 + k, n_objects=1, sample_id=f"r{k}").sample for k in range(6)]
    model, _ = train_model(samples, TrainingConfig(forest=ForestConfig(n_estimators=8), n_jobs=1, ranking_folds=0))
    root = tmp_path_factory.mktemp("trained")
    ModelStore(root).publish("grasp-forest", model, {"note": "v1"})
    return root


@pytest.fixture
def store(trained: Path, tmp_path: Path) -> Path:
    shutil.copytree(trained, tmp_path / "store")
    return tmp_path / "store"


def _publish_again(store: Path, *, activate: bool = True) -> str:
    models = ModelStore(store)
    stored = models.load("grasp-forest", "v0001")
    return models.publish("grasp-forest", stored.model, {"note": "again"}, activate=activate).version


def test_a_replica_follows_the_pointer_and_skips_a_broken_version(store: Path) -> None:
    with TestClient(create_app(Settings(model_store_dir=store, reload_interval_s=0.1))) as client:
        assert client.get("/ready").json()["model_version"] == "v0001"
        _publish_again(store)  # v0002, activated
        wait_until(lambda: client.get("/ready").json()["model_version"] == "v0002")
        assert client.get("/models").json()["serving"] == "grasp-forest/v0002"
        # A version altered after publishing, activated behind the API's back: not loaded, v0002 keeps serving.
        broken = _publish_again(store, activate=False)
        artefact = store / "grasp-forest" / broken / ARTEFACT
        artefact.write_bytes(artefact.read_bytes()[:-5])
        ModelStore(store).activate("grasp-forest", broken)
        time.sleep(0.5)
        assert client.get("/ready").json()["model_version"] == "v0002"
        # Rolled back to v0001 through the API: followed.
        assert client.post("/models/grasp-forest/v0001/activate").status_code == 200
        wait_until(lambda: client.get("/ready").json()["model_version"] == "v0001")


def test_a_pinned_version_is_not_followed(store: Path) -> None:
    settings = Settings(model_store_dir=store, model_version="v0001", reload_interval_s=0.1)
    with TestClient(create_app(settings)) as client:
        _publish_again(store)
        time.sleep(0.5)
        assert client.get("/ready").json()["model_version"] == "v0001"


def test_a_replica_started_without_a_model_serves_the_first_one(tmp_path: Path, trained: Path) -> None:
    with TestClient(create_app(Settings(model_store_dir=tmp_path, reload_interval_s=0.1))) as client:
        assert client.get("/ready").status_code == 503
        ModelStore(tmp_path).publish("grasp-forest", ModelStore(trained).load("grasp-forest").model, {})
        wait_until(lambda: client.get("/ready").status_code == 200)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def replicas(store: Path) -> Iterator[list[str]]:
    """Two uvicorn processes serving one store."""
    env = {**os.environ, "GRASP_MODEL_STORE_DIR": str(store), "GRASP_RELOAD_INTERVAL_S": "0.2"}
    env["GRASP_LOG_LEVEL"] = "WARNING"
    urls, servers = [], []
    for _ in range(2):
        port = _free_port()
        command = [sys.executable, "-m", "uvicorn", "--factory", "app.main:create_app", "--port", str(port)]
        servers.append(subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        urls.append(f"http://127.0.0.1:{port}")
    try:
        for url in urls:
            wait_until(lambda url=url: _ready(url), timeout_s=120)
        yield urls
    finally:
        for server in servers:
            server.terminate()
            server.wait(timeout=20)


def _ready(url: str) -> bool:
    try:
        return httpx.get(f"{url}/ready", timeout=2).status_code == 200
    except httpx.TransportError:
        return False


def test_two_replicas_swap_under_load_without_a_failed_request(replicas: list[str], store: Path) -> None:
    scene = make_scene(seed=801, n_objects=1)
    rgb = cv2.imencode(".png", cv2.cvtColor(scene.sample.frame.rgb, cv2.COLOR_RGB2BGR))[1].tobytes()
    depth_mm = np.nan_to_num(scene.sample.frame.depth_m * 1000.0, nan=0.0)  # 0 = no measurement
    depth = cv2.imencode(".png", np.rint(depth_mm).astype(np.uint16))[1].tobytes()
    intrinsics = scene.sample.frame.intrinsics
    assert intrinsics is not None
    data = {"intrinsics": f"{intrinsics.fx},{intrinsics.fy},{intrinsics.cx},{intrinsics.cy}"}
    new_version = _publish_again(store, activate=False)

    def grasp(k: int) -> tuple[int, str | None]:
        url = replicas[k % 2]
        files = {"rgb": ("r.png", rgb, "image/png"), "depth": ("d.png", depth, "image/png")}
        response = httpx.post(f"{url}/grasp", files=files, data=data, timeout=60)
        return response.status_code, response.json().get("model_version")

    with concurrent.futures.ThreadPoolExecutor(max_workers=8) as pool:
        pending = [pool.submit(grasp, k) for k in range(16)]
        activated = httpx.post(f"{replicas[0]}/models/grasp-forest/{new_version}/activate", timeout=60)
        pending += [pool.submit(grasp, k) for k in range(16, 32)]
        answers = [p.result() for p in pending]
    assert activated.status_code == 200
    assert all(status == 200 for status, _ in answers), answers
    assert {version for _, version in answers} <= {"v0001", new_version}
    for url in replicas:
        wait_until(lambda url=url: httpx.get(f"{url}/ready", timeout=5).json()["model_version"] == new_version)
