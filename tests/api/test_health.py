from __future__ import annotations

from pathlib import Path

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from app.api.errors import status_for
from app.config import Settings
from app.errors import (
    EmptyDepthError,
    GraspError,
    ImageDecodeError,
    ModelNotLoaded,
    ModelStoreError,
    NoObjectFound,
)
from app.main import create_app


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
    assert response.json() == {"ready": False, "reason": f"no model in {tmp_path / 'grasp-forest'}"}


@pytest.mark.parametrize(
    ("error", "status", "code"),
    [
        pytest.param(ImageDecodeError("bad png"), 422, "image_decode", id="decode"),
        pytest.param(EmptyDepthError("no depth"), 422, "empty_depth", id="empty-depth"),
        pytest.param(NoObjectFound("nothing"), 422, "no_object_found", id="no-object"),
        pytest.param(ModelNotLoaded("none"), 503, "model_not_loaded", id="no-model"),
        pytest.param(ModelStoreError("corrupt"), 503, "model_store_error", id="store"),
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
