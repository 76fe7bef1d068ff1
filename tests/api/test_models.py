from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app
from app.store import ARTEFACT, LATEST, ModelStore
from tests.factories import make_grasp_model


@pytest.fixture
def store(tmp_path: Path) -> Path:
    """grasp-forest v0001 and v0002 (active), and other v0001."""
    models = ModelStore(tmp_path)
    for seed in (1, 2):
        models.publish("grasp-forest", make_grasp_model(seed), {"note": f"seed {seed}"})
    models.publish("other", make_grasp_model(3), {"note": "another name"})
    return tmp_path


def _client(store: Path, **settings: object) -> TestClient:
    return TestClient(create_app(Settings(model_store_dir=store, **settings)))


def test_models_lists_every_version_with_the_active_one(store: Path) -> None:
    with _client(store) as client:
        body = client.get("/models").json()
    assert body["serving"] == "grasp-forest/v0002"
    by_name = {m["name"]: m for m in body["models"]}
    assert set(by_name) == {"grasp-forest", "other"}
    forest = by_name["grasp-forest"]
    assert forest["active_version"] == "v0002"
    assert [(v["version"], v["active"]) for v in forest["versions"]] == [("v0001", False), ("v0002", True)]
    assert all(v["feature_set"] == "thesis-v1" and v["artefact_bytes"] > 0 for v in forest["versions"])


def test_a_versions_metadata(store: Path) -> None:
    with _client(store) as client:
        body = client.get("/models/grasp-forest/v0001").json()
    assert body["note"] == "seed 1" and body["version"] == "v0001" and body["active"] is False
    assert len(body["sha256"]) == 64 and "environment" in body


@pytest.mark.parametrize(
    ("path", "status", "code"),
    [
        pytest.param("/models/grasp-forest/v0009", 404, "model_not_found", id="no-version"),
        pytest.param("/models/nothing/v0001", 404, "model_not_found", id="no-name"),
        pytest.param("/models/grasp-forest/latest", 422, "invalid_request", id="not-a-version"),
        pytest.param("/models/.hidden/v0001", 422, "invalid_request", id="dot-name"),
        pytest.param("/models/grasp-forest/v0001%2F..", 404, "not_found", id="encoded-slash-no-route"),
    ],
)
def test_unknown_or_malformed_versions(store: Path, path: str, status: int, code: str) -> None:
    with _client(store) as client:
        response = client.get(path)
    assert response.status_code == status and response.json()["code"] == code


def test_activation_rolls_back_and_forward(store: Path) -> None:
    with _client(store) as client:
        back = client.post("/models/grasp-forest/v0001/activate")
        assert back.status_code == 200
        assert back.json() == {"name": "grasp-forest", "version": "v0001", "previous_version": "v0002"}
        assert (store / "grasp-forest" / LATEST).read_text().strip() == "v0001"
        assert client.get("/models").json()["models"][0]["active_version"] == "v0001"
        forward = client.post("/models/grasp-forest/v0002/activate").json()
        assert forward["previous_version"] == "v0001"
    assert ModelStore(store).active_version("grasp-forest") == "v0002"


def test_a_tampered_version_is_not_activated(store: Path) -> None:
    artefact = store / "grasp-forest" / "v0001" / ARTEFACT
    artefact.write_bytes(artefact.read_bytes()[:-10])
    with _client(store) as client:
        response = client.post("/models/grasp-forest/v0001/activate")
        assert response.status_code == 409 and response.json()["code"] == "activation_refused"
        assert "sha256" in response.json()["detail"]
        assert client.post("/models/grasp-forest/v0007/activate").status_code == 404
    assert ModelStore(store).active_version("grasp-forest") == "v0002"


@pytest.mark.parametrize(
    ("settings", "method", "path", "headers", "status"),
    [
        pytest.param({}, "post", "/models/grasp-forest/v0001/activate", {}, 200, id="no-key-configured-open"),
        pytest.param({"api_key": "s3cret"}, "post", "/models/grasp-forest/v0001/activate", {}, 401, id="missing"),
        pytest.param(
            {"api_key": "s3cret"}, "post", "/models/grasp-forest/v0001/activate", {"X-API-Key": "nope"}, 403, id="wrong"
        ),
        pytest.param(
            {"api_key": "s3cret"}, "post", "/models/grasp-forest/v0001/activate", {"X-API-Key": "s3cret"}, 200, id="ok"
        ),
        pytest.param({"api_key": "s3cret"}, "get", "/models", {}, 200, id="reading-open"),
        pytest.param({"api_key": "s3cret"}, "get", "/health", {}, 200, id="health-open"),
        pytest.param({"api_key": "s3cret", "api_key_all": True}, "get", "/models", {}, 401, id="all-models"),
        pytest.param({"api_key": "s3cret", "api_key_all": True}, "get", "/health", {}, 401, id="all-health"),
        pytest.param({"api_key": "s3cret", "api_key_all": True}, "post", "/grasp", {}, 401, id="all-grasp"),
        pytest.param(
            {"api_key": "s3cret", "api_key_all": True}, "get", "/ready", {"X-API-Key": "s3cret"}, 200, id="all-with-key"
        ),
        pytest.param({"api_key_all": True}, "get", "/health", {}, 200, id="all-without-a-key-configured"),
    ],
)
def test_the_api_key(store: Path, settings: dict, method: str, path: str, headers: dict[str, str], status: int) -> None:
    with _client(store, **settings) as client:
        response = client.request(method, path, headers=headers)
    assert response.status_code == status, response.text
    if status in (401, 403):
        assert response.json()["code"] == ("api_key_missing" if status == 401 else "api_key_invalid")
