"""``/train`` end to end: each refusal before a job starts, then real jobs (child processes) on small synthetic
data: one that succeeds, a second submission while it runs (409), a cancel, and a worker killed mid-way."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.datasets.synthetic import write_cornell_folder
from app.main import create_app
from app.store import ModelStore
from app.training import jobs as jobs_module
from app.training import launcher
from tests.factories import make_grasp_model, make_scene
from tests.waiting import wait_until

#: Small and quick: a job takes a few seconds, most of it the worker's imports.
QUICK = {"forest": {"n_estimators": 8}, "search_rounds": 1, "ranking_folds": 0, "cv_folds": 2, "n_jobs": 1}
#: Enough work to be caught running (a kill): more trees, more rounds, the ranking study.
SLOW = {"forest": {"n_estimators": 128}, "search_rounds": 3, "ranking_folds": 3, "cv_folds": 2, "n_jobs": 1}


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("data")
    scenes = [make_scene(seed=700 + k, n_objects=1, sample_id=f"t{k}") for k in range(4)]
    write_cornell_folder(scenes, root / "cornell")
    write_cornell_folder(scenes[:2], root / "bad")
    with (root / "bad" / "pcd0100cpos.txt").open("a") as cpos:
        cpos.write("1.0 2.0 3.0\n")
    (root / "empty").mkdir()
    (root / "notes.txt").write_text("no dataset\n")
    os.symlink(root.parent, root / "escape")
    return root


@pytest.fixture
def store(tmp_path: Path) -> Path:
    ModelStore(tmp_path).publish("grasp-forest", make_grasp_model(1), {"note": "the model before any job"})
    return tmp_path


@pytest.fixture
def client(store: Path, data: Path) -> Iterator[TestClient]:
    with TestClient(create_app(Settings(model_store_dir=store, data_roots=(data,), api_key="k"))) as test_client:
        test_client.headers["X-API-Key"] = "k"
        yield test_client


def _wait(client: TestClient, job_id: str, until: tuple[str, ...], timeout_s: float = 120.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        body = client.get(f"/train/{job_id}").json()
        if body["state"] in until:
            return body
        time.sleep(0.2)
    raise AssertionError(f"job {job_id} never reached {until}: {body}")


@pytest.mark.parametrize(
    ("body", "status", "code"),
    [
        pytest.param({"dataset_path": "/etc"}, 403, "dataset_path_refused", id="outside-roots"),
        pytest.param({"dataset_path": "{data}/../../etc"}, 403, "dataset_path_refused", id="traversal"),
        pytest.param({"dataset_path": "{data}/escape"}, 403, "dataset_path_refused", id="symlink-escape"),
        pytest.param({"dataset_path": "{data}/missing"}, 422, "dataset_not_found", id="missing"),
        pytest.param({"dataset_path": "{data}/notes.txt"}, 422, "dataset_not_found", id="a-file"),
        pytest.param({"dataset_path": "{data}/empty"}, 422, "dataset_not_found", id="not-a-dataset"),
        pytest.param({"dataset_path": "{data}/bad"}, 422, "annotation_format", id="bad-annotation"),
        pytest.param({"dataset_path": "{data}/cornell", "config": {"forest": {"n_estimators": 0}}}, 422,
                     "invalid_field", id="bad-config"),
        pytest.param({"dataset_path": "{data}/cornell", "config": {"no_such": 1}}, 422, "invalid_field",
                     id="unknown-config-key"),
        pytest.param({"dataset_path": "{data}/cornell", "config": {"scorer_solver": "sgd"}}, 422, "invalid_field",
                     id="bad-scorer-solver"),
        pytest.param({"dataset_path": "{data}/cornell", "config": {"mirror_trials": "yes"}}, 422, "invalid_field",
                     id="bad-mirror-trials"),
        pytest.param({"dataset_path": "{data}/cornell", "config": {"search_per_opening": 1}}, 422,
                     "invalid_field", id="bad-search-per-opening"),
        pytest.param({"dataset_path": "{data}/cornell", "config": {"forest": {"min_samples_leaf": 0}}}, 422,
                     "invalid_field", id="bad-leaf-size"),
        pytest.param({"dataset_path": "{data}/cornell", "config": {"excluded_feature_groups": ["vfh", "nose"]}}, 422,
                     "invalid_field", id="unknown-feature-group"),
        pytest.param({"dataset_path": "{data}/cornell", "config": {"excluded_feature_groups": 3}}, 422,
                     "invalid_field", id="feature-groups-not-a-list"),
        pytest.param({"dataset_path": "{data}/cornell", "config": {"booster": {"num_leaves": 1}}}, 422,
                     "invalid_field", id="bad-booster-leaves"),
        pytest.param({"dataset_path": "{data}/cornell", "config": {"booster": {"trees": 10}}}, 422,
                     "invalid_field", id="unknown-booster-key"),
        pytest.param({"dataset_path": "{data}/cornell", "config": {"booster": 1}}, 422,
                     "invalid_field", id="booster-not-an-object"),
        pytest.param({"dataset_path": "{data}/cornell", "config": {"scorer_blas_threads": 0}}, 422,
                     "invalid_field", id="bad-scorer-blas-threads"),
        pytest.param({"dataset_path": "{data}/cornell", "config": {"cv_folds": 5}}, 422, "invalid_field",
                     id="more-folds-than-objects"),
        pytest.param({"dataset_paths": ["{data}/cornell", "{data}/bad"], "config": {"cv_folds": 5}}, 422,
                     "annotation_format", id="folds-checked-after-the-paths"),
        pytest.param({"dataset_path": "{data}/cornell", "name": "../x"}, 422, "invalid_request", id="bad-name"),
        pytest.param({}, 422, "invalid_request", id="no-dataset"),
        pytest.param({"dataset_path": "{data}/cornell", "dataset_paths": ["{data}/cornell"]}, 422,
                     "invalid_request", id="both-forms"),
        pytest.param({"dataset_path": "{data}/cornell", "colour": "red"}, 422, "invalid_request", id="extra-key"),
    ],
)  # fmt: skip
def test_refusals_before_any_job_starts(
    client: TestClient, store: Path, data: Path, body: dict, status: int, code: str
) -> None:
    filled = {k: v.format(data=data) if isinstance(v, str) else v for k, v in body.items()}
    if "dataset_paths" in filled:
        filled["dataset_paths"] = [p.format(data=data) for p in filled["dataset_paths"]]
    response = client.post("/train", json=filled)
    assert (response.status_code, response.json()["code"]) == (status, code), response.text
    if code == "annotation_format":
        assert "pcd0100cpos.txt:" in response.json()["detail"]
    if body.get("config", {}).get("cv_folds") == 5 and code == "invalid_field":
        assert "the 2 objects of the largest dataset" in response.json()["detail"]
    assert (
        client.get("/train").json()["jobs"] == [] and not (store / jobs_module.JOBS_DIR / "grasp-forest.lock").exists()
    )


@pytest.mark.parametrize(
    ("settings", "headers", "status", "code"),
    [
        pytest.param({"data_roots": ()}, {}, 403, "dataset_path_refused", id="no-roots-configured"),
        pytest.param({"api_key": "k"}, {}, 401, "api_key_missing", id="no-key"),
        pytest.param({"api_key": "k"}, {"X-API-Key": "x"}, 403, "api_key_invalid", id="wrong-key"),
    ],
)
def test_who_may_train(store: Path, data: Path, settings: dict, headers: dict, status: int, code: str) -> None:
    with TestClient(create_app(Settings(model_store_dir=store, **{"data_roots": (data,), **settings}))) as client:
        response = client.post("/train", json={"dataset_path": str(data / "cornell")}, headers=headers)
        assert (response.status_code, response.json()["code"]) == (status, code)
        if code == "dataset_path_refused":
            assert "GRASP_DATA_ROOTS" in response.json()["detail"]
        assert client.get("/train").status_code == 200  # reading stays open without GRASP_API_KEY_ALL


def test_a_job_runs_to_a_new_active_version_and_a_second_one_waits(client: TestClient, store: Path, data: Path) -> None:
    response = client.post("/train", json={"dataset_paths": [str(data / "cornell")], "config": QUICK})
    assert response.status_code == 202, response.text
    job_id = response.json()["job_id"]
    assert response.headers["location"] == response.json()["status_url"]
    again = client.post("/train", json={"dataset_path": str(data / "cornell"), "config": QUICK})
    assert again.status_code == 409 and again.json()["job_id"] == job_id
    body = _wait(client, job_id, ("succeeded", "failed"))
    assert body["state"] == "succeeded", body
    assert body["version"] == "v0002" and body["progress"] == 1.0
    cv = body["cross_validation"]  # the recipe's top-1 detection on held-out objects, the README's metric
    assert (cv["folds"], cv["split"], cv["images"]) == (2, "object", 4) and cv["metric"].startswith("top-1 detection")
    assert 0 <= cv["right"] <= 4 and cv["top1"] == round(cv["right"] / 4, 4)
    assert cv["per_dataset"] == {"cornell": {"images": 4, "right": cv["right"], "top1": cv["top1"]}}
    assert body["stages"] == ["reading", "features", "search round 1", "cross-validation", "publishing"]
    assert body["started_at"] <= body["ended_at"] and any("published grasp-forest v0002" in x for x in body["log_tail"])
    assert ModelStore(store).active_version("grasp-forest") == "v0002"
    assert ModelStore(store).metadata("grasp-forest", "v0002")["training_job"] == job_id
    listed = client.get("/train").json()["jobs"]
    assert [j["job_id"] for j in listed] == [job_id] and listed[0]["log_tail"] is None
    assert client.delete(f"/train/{job_id}").status_code == 409  # finished: nothing to cancel


def test_a_cancelled_job_publishes_nothing(
    client: TestClient, store: Path, data: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Cancelled where it is known to be: a worker that holds still in its features stage (a real one may finish
    # before the cancel lands).
    monkeypatch.setattr(launcher, "WORKER_MODULE", "tests.training.stage_pausing_worker")
    job_id = client.post("/train", json={"dataset_path": str(data / "cornell"), "config": QUICK}).json()["job_id"]
    wait_until(lambda: client.get(f"/train/{job_id}").json()["stage"] == "features", timeout_s=120)
    cancelling = client.delete(f"/train/{job_id}")
    assert cancelling.status_code == 202 and cancelling.json()["cancel_requested"] is True
    body = _wait(client, job_id, ("cancelled", "succeeded", "failed"), timeout_s=30)
    assert body["state"] == "cancelled" and body["ended_at"] is not None
    assert ModelStore(store).versions("grasp-forest") == ["v0001"]
    # The lock went with the worker: the name takes a new job at once.
    monkeypatch.setattr(launcher, "WORKER_MODULE", "app.training.worker")
    again = client.post("/train", json={"dataset_path": str(data / "cornell"), "config": QUICK})
    assert again.status_code == 202
    _wait(client, again.json()["job_id"], ("succeeded", "failed"))


def test_a_worker_killed_mid_way_is_failed_after_the_next_start(
    store: Path, data: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    settings = Settings(model_store_dir=store, data_roots=(data,))
    with TestClient(create_app(settings)) as client:
        job_id = client.post("/train", json={"dataset_path": str(data / "cornell"), "config": SLOW}).json()["job_id"]
        running = _wait(client, job_id, ("running",))
        os.kill(running["pid"], signal.SIGKILL)
        time.sleep(0.5)
        assert client.get(f"/train/{job_id}").json()["state"] == "running"  # its heartbeat is recent yet
    monkeypatch.setattr(jobs_module, "STALE_S", 0.5)  # rather than wait half a minute for the heartbeat to age
    time.sleep(0.6)
    with TestClient(create_app(settings)) as client:  # the next start
        body = client.get(f"/train/{job_id}").json()
        assert body["state"] == "failed" and "without a result" in body["error"] and body["ended_at"] is not None
        assert client.get("/ready").json()["model_version"] == "v0001"
    assert ModelStore(store).versions("grasp-forest") == ["v0001"]


def test_a_worker_killed_mid_publish_leaves_the_previous_model(
    store: Path, data: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(launcher, "WORKER_MODULE", "tests.training.pausing_worker")
    settings = Settings(model_store_dir=store, data_roots=(data,))
    with TestClient(create_app(settings)) as client:
        job_id = client.post("/train", json={"dataset_path": str(data / "cornell"), "config": QUICK}).json()["job_id"]
        wait_until(lambda: any((store / "grasp-forest").glob(".tmp-*/metadata.json")), timeout_s=120)
        body = client.get(f"/train/{job_id}").json()
        assert body["stage"] == "publishing"
        os.kill(body["pid"], signal.SIGKILL)
    monkeypatch.setattr(jobs_module, "STALE_S", 0.5)
    time.sleep(0.6)
    with TestClient(create_app(settings)) as client:
        body = client.get(f"/train/{job_id}").json()
        assert body["state"] == "failed" and "without a result" in body["error"]
        assert client.get("/ready").json()["model_version"] == "v0001"
    models = ModelStore(store)
    assert models.versions("grasp-forest") == ["v0001"] and models.active_version("grasp-forest") == "v0001"
    assert not list((store / "grasp-forest").glob(".tmp-*")), "the half-written version was cleared"
