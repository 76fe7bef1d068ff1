from __future__ import annotations

from pathlib import Path

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from app.api.errors import status_for
from app.config import Settings
from app.errors import (
    ActivationRefused,
    ApiKeyInvalid,
    ApiKeyMissing,
    DatasetNotFoundError,
    DatasetPathRefused,
    EmptyDepthError,
    GraspError,
    ImageDecodeError,
    ModelNotFoundError,
    ModelNotLoaded,
    ModelStoreError,
    NoObjectFound,
)
from app.main import create_app
from app.store import ModelStore
from tests.factories import make_grasp_model


@pytest.fixture
def client(tmp_path: Path):
    with TestClient(create_app(Settings(model_store_dir=tmp_path))) as test_client:
        yield test_client


def test_health_answers_at_once(client: TestClient) -> None:
    response = client.get("/health")
    assert response.status_code == 200
    assert response.json()["status"] == "ok"


def test_ready_is_503_without_a_model(client: TestClient, tmp_path: Path) -> None:
    response = client.get("/ready")
    assert response.status_code == 503
    body = response.json()
    assert body["ready"] is False and body["model"] is None
    assert body["reason"] == f"no model in {tmp_path / 'grasp-forest'}"


@pytest.mark.parametrize(
    ("error", "status", "code"),
    [
        pytest.param(ImageDecodeError("bad png"), 422, "image_decode", id="decode"),
        pytest.param(EmptyDepthError("no depth"), 422, "empty_depth", id="empty-depth"),
        pytest.param(NoObjectFound("nothing"), 422, "no_object_found", id="no-object"),
        pytest.param(ModelNotLoaded("none"), 503, "model_not_loaded", id="no-model"),
        pytest.param(ModelStoreError("corrupt"), 503, "model_store_error", id="store"),
        pytest.param(ModelNotFoundError("no v9"), 404, "model_not_found", id="no-version"),
        pytest.param(ActivationRefused("tampered"), 409, "activation_refused", id="activation"),
        pytest.param(DatasetPathRefused("outside"), 403, "dataset_path_refused", id="outside-roots"),
        pytest.param(DatasetNotFoundError("missing"), 422, "dataset_not_found", id="no-dataset"),
        pytest.param(ApiKeyMissing("no key"), 401, "api_key_missing", id="no-key"),
        pytest.param(ApiKeyInvalid("wrong key"), 403, "api_key_invalid", id="wrong-key"),
        pytest.param(GraspError("other"), 500, "grasp_error", id="root"),
    ],
)
def test_domain_errors_map_to_json(error: GraspError, status: int, code: str) -> None:
    assert status_for(error) == status
    app: FastAPI = create_app(Settings())

    @app.get("/boom")
    def boom() -> None:
        raise error

    response = TestClient(app, raise_server_exceptions=False).get("/boom")
    assert response.status_code == status
    assert response.json() == {"detail": str(error), "code": code}


def test_openapi_documents_the_health_routes(client: TestClient) -> None:
    paths = client.get("/openapi.json").json()["paths"]
    assert {"/health", "/ready"} <= set(paths)


def test_ready_reports_the_loaded_model(tmp_path: Path) -> None:
    ModelStore(tmp_path).publish("grasp-forest", make_grasp_model(1), {})
    with TestClient(create_app(Settings(model_store_dir=tmp_path))) as client:
        response = client.get("/ready")
    assert response.status_code == 200
    assert response.json() == {
        "ready": True,
        "reason": None,
        "model": "grasp-forest",
        "model_version": "v0001",
        "feature_set": "thesis-v1",
    }


def test_a_tampered_model_keeps_the_service_unready_with_the_reason(tmp_path: Path) -> None:
    ModelStore(tmp_path).publish("grasp-forest", make_grasp_model(1), {})
    artefact = tmp_path / "grasp-forest" / "v0001" / "model.skops"
    artefact.write_bytes(artefact.read_bytes()[:-10])
    with TestClient(create_app(Settings(model_store_dir=tmp_path))) as client:
        response = client.get("/ready")
        assert client.get("/health").status_code == 200
    assert response.status_code == 503
    assert response.json()["reason"].startswith("model_integrity:")
