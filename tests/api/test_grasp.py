from __future__ import annotations

import base64
import io
import threading
from pathlib import Path

import cv2
import numpy as np
import pytest
import tifffile
from fastapi.testclient import TestClient
from pydantic import ValidationError

from app.config import Settings
from app.core.detector import DetectorConfig, GraspDetector
from app.core.rgbd import RGBDFrame, depth_to_range
from app.core.search import SearchConfig
from app.main import create_app
from app.store import ModelStore
from app.training.train import ForestConfig, TrainingConfig, train_model
from tests.factories import KINECT, make_scene

INTRINSICS = f"{KINECT.fx},{KINECT.fy},{KINECT.cx},{KINECT.cy}"


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    samples = [make_scene(seed=500 + k, n_objects=1, sample_id=f"a{k}").sample for k in range(8)]
    model, _ = train_model(samples, TrainingConfig(forest=ForestConfig(n_estimators=16), n_jobs=1))
    root = tmp_path_factory.mktemp("store")
    ModelStore(root).publish("grasp-forest", model, {"note": "api tests"})
    return root


@pytest.fixture(scope="module")
def client(store: Path):
    with TestClient(create_app(Settings(model_store_dir=store))) as test_client:
        yield test_client


@pytest.fixture(scope="module")
def scene():
    return make_scene(seed=600, n_objects=1)


def _png(rgb: np.ndarray) -> bytes:
    return cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))[1].tobytes()


def _depth_png_mm(depth_m: np.ndarray) -> bytes:
    return cv2.imencode(".png", np.nan_to_num(depth_m * 1000).astype(np.uint16))[1].tobytes()


def _tiff(values: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    tifffile.imwrite(buffer, values.astype(np.float32))
    return buffer.getvalue()


def _files(scene, **extra) -> dict:
    files = {"rgb": ("rgb.png", _png(scene.sample.frame.rgb), "image/png")}
    files["depth"] = ("depth.png", _depth_png_mm(scene.sample.frame.depth_m), "image/png")
    files.update(extra)
    return files


def test_grasp_answers_what_the_detector_finds_with_its_pose(client: TestClient, scene) -> None:
    response = client.post("/grasp", files=_files(scene), data={"intrinsics": INTRINSICS, "top_k": "3"})
    assert response.status_code == 200, response.text
    body = response.json()
    best = body["best"]
    # The HTTP answer is the in-process detector's on the same (millimetre-quantised) frame.
    frame = RGBDFrame(
        rgb=scene.sample.frame.rgb, depth_m=np.round(scene.sample.frame.depth_m * 1000) / 1000, intrinsics=KINECT
    )
    expected = client.app.state.service.detector.detect(frame, top_k=3).best.rectangle
    np.testing.assert_allclose([best["x"], best["y"], best["angle_rad"]], [expected.x, expected.y, expected.angle])
    ys, xs = np.nonzero(scene.sample.mask)
    assert xs.min() - 40 <= best["x"] <= xs.max() + 40 and ys.min() - 40 <= best["y"] <= ys.max() + 40
    assert 1 <= len(body["grasps"]) <= 3 and body["grasps"][0] == best
    assert len(best["corners"]) == 4 and 0 <= best["probability"] <= 1 and 0 <= best["forest_probability"] <= 1
    pose = body["pose"]
    assert pose["frame_id"] == "camera_optical" and 0.4 < pose["position_m"][2] < 1.0
    assert pose["opening_m"] > 0 and len(pose["quaternion_xyzw"]) == 4
    assert body["pose_base"] is None and body["pose_unavailable_reason"] is None
    assert body["inputs_used"]["depth"] and body["inputs_used"]["intrinsics"]
    assert set(body["timings_ms"]) >= {"decode", "foreground", "features", "step1", "step2", "pose", "total"}
    assert body["model"] == "grasp-forest" and body["model_version"] == "v0001"


@pytest.mark.parametrize("per_opening", [True, False])
def test_the_first_steps_quota_follows_the_setting(store: Path, scene, per_opening: bool) -> None:
    """``GRASP_SEARCH_PER_OPENING`` (on by default) decides how the first step chooses its candidates: the answer
    is the in-process detector's with that setting."""
    settings = Settings(model_store_dir=store, search_per_opening=per_opening)
    assert Settings(model_store_dir=store).search_per_opening
    frame = RGBDFrame(
        rgb=scene.sample.frame.rgb, depth_m=np.round(scene.sample.frame.depth_m * 1000) / 1000, intrinsics=KINECT
    )
    with TestClient(create_app(settings)) as service:
        response = service.post("/grasp", files=_files(scene), data={"intrinsics": INTRINSICS, "top_k": "5"})
        model = service.app.state.service.detector.model
    assert response.status_code == 200, response.text
    answered = [[g["x"], g["y"], g["angle_rad"]] for g in response.json()["grasps"]]
    expected = {
        flag: GraspDetector(model, DetectorConfig(search=SearchConfig(per_opening=flag))).detect(frame, top_k=5)
        for flag in (True, False)
    }
    rectangles = {
        flag: [[g.rectangle.x, g.rectangle.y, g.rectangle.angle] for g in d.grasps] for flag, d in expected.items()
    }
    np.testing.assert_allclose(answered, rectangles[per_opening])
    assert rectangles[True] != rectangles[False]  # the setting matters on this frame


def test_a_bad_search_setting_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GRASP_SEARCH_PER_OPENING", "sometimes")
    with pytest.raises(ValidationError):
        Settings()
    monkeypatch.setenv("GRASP_SEARCH_PER_OPENING", "false")
    assert not Settings().search_per_opening


def test_range_tiff_with_a_preset_and_a_base_transform(client: TestClient, scene) -> None:
    range_m = depth_to_range(scene.sample.frame.depth_m, KINECT)
    files = _files(scene, depth=("d.tiff", _tiff(range_m), "image/tiff"))
    transform = " ".join(str(v) for v in np.eye(4).ravel())
    data = {"intrinsics": "kinect_v1", "depth_kind": "range", "camera_to_base": transform, "approach": "normal"}
    response = client.post("/grasp", files=files, data=data)
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["pose_base"]["frame_id"] == "base"
    np.testing.assert_allclose(body["pose_base"]["position_m"], body["pose"]["position_m"], atol=1e-9)


def test_rgb_only_answers_without_a_pose(client: TestClient, scene) -> None:
    files = {"rgb": ("rgb.png", _png(scene.sample.frame.rgb), "image/png")}
    response = client.post("/grasp", files=files)
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["pose"] is None and "no depth" in body["pose_unavailable_reason"]
    assert body["inputs_used"]["depth"] is False and body["inputs_used"]["foreground_source"] == "colour"


def test_overlay_as_base64_and_as_png(client: TestClient, scene) -> None:
    data = {"intrinsics": INTRINSICS, "overlay": "true"}
    body = client.post("/grasp", files=_files(scene), data=data).json()
    image = cv2.imdecode(np.frombuffer(base64.b64decode(body["overlay_png_base64"]), np.uint8), cv2.IMREAD_COLOR)
    assert image.shape == scene.sample.frame.rgb.shape
    response = client.post(
        "/grasp", files=_files(scene), data={"intrinsics": INTRINSICS}, headers={"Accept": "image/png"}
    )
    assert response.status_code == 200 and response.headers["content-type"] == "image/png"
    assert response.content.startswith(b"\x89PNG")


def test_mask_and_roi_restrict_the_search(client: TestClient, scene) -> None:
    mask = (scene.sample.mask * 255).astype(np.uint8)
    files = _files(scene, mask=("mask.png", cv2.imencode(".png", mask)[1].tobytes(), "image/png"))
    body = client.post("/grasp", files=files, data={"intrinsics": INTRINSICS}).json()
    assert body["inputs_used"]["mask"] and body["inputs_used"]["foreground_source"] == "mask"
    ys, xs = np.nonzero(scene.sample.mask)
    roi = f"{xs.min()},{ys.min()},{xs.max() + 1},{ys.max() + 1}"
    body = client.post("/grasp", files=_files(scene), data={"intrinsics": INTRINSICS, "roi": roi}).json()
    assert body["inputs_used"]["roi"] and xs.min() - 1 <= body["best"]["x"] <= xs.max() + 1


def test_an_excluded_grasp_is_not_answered_again(client: TestClient, scene) -> None:
    first = client.post("/grasp", files=_files(scene), data={"intrinsics": INTRINSICS, "top_k": "3"}).json()["best"]
    tried = [first[k] for k in ("x", "y", "angle_rad", "opening_px", "jaw_px")]
    for text in (",".join(map(str, tried)), f"[{tried}]".replace("'", "")):  # five numbers, or a JSON list of lists
        response = client.post("/grasp", files=_files(scene), data={"intrinsics": INTRINSICS, "exclude": text})
        assert response.status_code == 200, response.text
        best = response.json()["best"]
        assert [best[k] for k in ("x", "y", "angle_rad")] != tried[:3]


def test_a_probability_floor_is_honoured_by_every_grasp_answered(client: TestClient, scene) -> None:
    """``min_probability``: the answer's grasps all clear it; above every candidate, 422 no_object_found."""
    first = client.post("/grasp", files=_files(scene), data={"intrinsics": INTRINSICS, "top_k": "5"}).json()
    floor = sorted(g["probability"] for g in first["grasps"])[len(first["grasps"]) // 2]
    data = {"intrinsics": INTRINSICS, "top_k": "5", "min_probability": str(floor)}
    response = client.post("/grasp", files=_files(scene), data=data)
    assert response.status_code == 200, response.text
    assert all(g["probability"] >= floor for g in response.json()["grasps"])
    data["min_probability"] = "0.9999"
    refused = client.post("/grasp", files=_files(scene), data=data)
    assert refused.status_code == 422 and refused.json()["code"] == "no_object_found"


def test_an_avoided_disc_moves_the_answer_out_of_it_and_says_so(client: TestClient, scene) -> None:
    first = client.post("/grasp", files=_files(scene), data={"intrinsics": INTRINSICS, "top_k": "3"}).json()
    assert first["avoid"] is None
    x, y = first["best"]["x"], first["best"]["y"]
    for text in (f"{x},{y},5", f"[[{x},{y},5]]"):  # three numbers, or a JSON list of lists
        response = client.post("/grasp", files=_files(scene), data={"intrinsics": INTRINSICS, "avoid": text})
        assert response.status_code == 200, response.text
        body = response.json()
        assert body["avoid"] == "applied"
        assert np.hypot(body["best"]["x"] - x, body["best"]["y"] - y) > 5
    everywhere = client.post("/grasp", files=_files(scene), data={"intrinsics": INTRINSICS, "avoid": "320,240,800"})
    assert everywhere.status_code == 200, everywhere.text
    assert everywhere.json()["avoid"] == "dropped"
    assert everywhere.json()["best"]["x"] == x and everywhere.json()["best"]["y"] == y


def test_the_depth_cues_are_found_on_the_depth_thread_when_the_foreground_is_automatic(
    client: TestClient, scene, monkeypatch: pytest.MonkeyPatch
) -> None:
    threads: list[str] = []
    original = GraspDetector.depth_cues

    def recorded(self: GraspDetector, depth_m: np.ndarray, intrinsics):
        threads.append(threading.current_thread().name)
        return original(self, depth_m, intrinsics)

    monkeypatch.setattr(GraspDetector, "depth_cues", recorded)
    response = client.post("/grasp", files=_files(scene), data={"intrinsics": INTRINSICS})
    assert response.status_code == 200, response.text
    assert response.json()["inputs_used"]["foreground_source"] == "depth+colour"
    assert len(threads) == 1 and threads[0].startswith("decode-depth")
    threads.clear()
    ys, xs = np.nonzero(scene.sample.mask)
    roi = f"{xs.min()},{ys.min()},{xs.max() + 1},{ys.max() + 1}"
    assert client.post("/grasp", files=_files(scene), data={"intrinsics": INTRINSICS, "roi": roi}).status_code == 200
    assert threads == []  # a request that says where the object is needs no cues


@pytest.mark.parametrize(
    ("change", "status", "code"),
    [
        (lambda f, d: f.update(rgb=("x.png", b"not an image", "image/png")), 422, "image_decode"),
        (lambda f, d: f.update(depth=("d.png", _depth_png_mm(np.ones((10, 20))), "image/png")), 422, "frame_shape"),
        # (the depth's cues are found on the decode thread before the frame refuses a depth without a valid pixel)
        (lambda f, d: f.update(depth=("d.png", _depth_png_mm(np.zeros((480, 640))), "image/png")), 422, "empty_depth"),
        (lambda f, d: d.update(intrinsics="1,2,3"), 422, "invalid_intrinsics"),
        (lambda f, d: d.update(intrinsics="no_such_camera"), 422, "invalid_intrinsics"),
        (lambda f, d: (d.pop("intrinsics"), d.update(depth_kind="range")), 422, "invalid_intrinsics"),
        (lambda f, d: d.update(roi="0,0,9999,10"), 422, "invalid_field"),
        (lambda f, d: d.update(camera_to_base="1,2,3"), 422, "invalid_field"),
        (lambda f, d: d.update(exclude="320,240,0,40"), 422, "invalid_field"),  # not five numbers a rectangle
        (lambda f, d: d.update(exclude="[[320,240,0,40,10],[1,2]]"), 422, "invalid_field"),
        (lambda f, d: d.update(exclude="900,240,0,40,10"), 422, "invalid_field"),  # its centre off the image
        (lambda f, d: d.update(exclude="320,240,0,0,10"), 422, "invalid_field"),  # no opening
        (lambda f, d: d.update(exclude="320,240,0,nan,10"), 422, "invalid_field"),
        (lambda f, d: d.update(exclude=",".join(["320,240,0,40,10"] * 51)), 422, "invalid_field"),  # over 50
        (lambda f, d: d.update(avoid="320,240"), 422, "invalid_field"),  # not three numbers a disc
        (lambda f, d: d.update(avoid="[[320,240,5],[1,2]]"), 422, "invalid_field"),
        (lambda f, d: d.update(avoid="900,240,5"), 422, "invalid_field"),  # its centre off the image
        (lambda f, d: d.update(avoid="320,240,0"), 422, "invalid_field"),  # no radius
        (lambda f, d: d.update(avoid="320,240,inf"), 422, "invalid_field"),
        (lambda f, d: d.update(avoid=",".join(["320,240,5"] * 51)), 422, "invalid_field"),  # over 50
        (lambda f, d: d.update(top_k="0"), 422, "invalid_request"),
        (lambda f, d: d.update(min_probability="1"), 422, "invalid_request"),  # a floor nothing can clear
        (lambda f, d: d.update(min_probability="-0.1"), 422, "invalid_request"),
        (lambda f, d: f.pop("rgb"), 422, "invalid_request"),
    ],
)
def test_bad_requests_get_a_clear_4xx(client: TestClient, scene, change, status: int, code: str) -> None:
    files, data = _files(scene), {"intrinsics": INTRINSICS}
    change(files, data)
    response = client.post("/grasp", files=files, data=data)
    assert response.status_code == status, response.text
    assert response.json()["code"] == code
    assert isinstance(response.json()["detail"], str) and response.json()["detail"]


def test_an_empty_scene_is_no_object_found(client: TestClient) -> None:
    rgb = np.full((120, 160, 3), 200, dtype=np.uint8)
    depth = np.full((120, 160), 0.8)
    files = {"rgb": ("r.png", _png(rgb), "image/png"), "depth": ("d.png", _depth_png_mm(depth), "image/png")}
    response = client.post("/grasp", files=files, data={"intrinsics": "kinect_v1"})
    assert response.status_code == 422 and response.json()["code"] == "no_object_found"


def test_uploads_over_the_limit_get_413(store: Path, scene) -> None:
    with TestClient(create_app(Settings(model_store_dir=store, max_upload_bytes=1000))) as small:
        response = small.post("/grasp", files=_files(scene), data={"intrinsics": INTRINSICS})
    assert response.status_code == 413 and response.json()["code"] == "upload_too_large"


def test_without_a_model_grasp_is_503(tmp_path: Path, scene) -> None:
    with TestClient(create_app(Settings(model_store_dir=tmp_path))) as empty:
        response = empty.post("/grasp", files=_files(scene))
    assert response.status_code == 503 and response.json()["code"] == "model_not_loaded"


def test_openapi_documents_the_route(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    operation = spec["paths"]["/grasp"]["post"]
    assert {"200", "413", "422", "503"} <= set(operation["responses"])
    assert "GraspResponse" in spec["components"]["schemas"]


def test_the_gripper_sets_the_searched_sizes_at_the_objects_depth(client: TestClient, scene) -> None:
    data = {"intrinsics": INTRINSICS, "gripper": "robotiq_2f85"}
    body = client.post("/grasp", files=_files(scene), data=data).json()
    sizes, scale = body["sizes"], body["scale"]
    assert sizes["source"] == "gripper" and sizes["note"] is None
    assert body["gripper"]["name"] == "robotiq_2f85" and body["gripper"]["max_opening_m"] == 0.085
    # The plate, 0.022 m, in pixels at the object's median depth: 0.022 · f / z.
    expected_jaw = 0.022 * KINECT.fx / scale["object_depth_m"]
    assert sizes["jaws_px"] == pytest.approx([expected_jaw], rel=1e-3)
    assert max(sizes["openings_px"]) == pytest.approx(0.085 * KINECT.fx / scale["object_depth_m"], rel=1e-3)
    # Never wider than the gripper opens (to within the crop's rounding: the view's x and y factors differ by a
    # fraction of a per cent).
    assert body["best"]["opening_px"] <= max(sizes["openings_px"]) * 1.005
    # Nor in metres at the grasp's own depth, where the pose measures it (every grasp of the answer).
    for grasp in body["grasps"]:
        assert grasp["opening_px"] <= max(sizes["openings_px"]) * 1.005
    assert body["pose"]["opening_m"] <= 0.085 * 1.005 and body["pose"]["jaw_m"] <= 0.022 * 1.005


def test_a_custom_gripper_and_one_that_cannot_be_converted(client: TestClient, scene) -> None:
    custom = '{"max_opening_m": 0.06, "plate_width_m": 0.015, "finger_depth_m": 0.05}'
    body = client.post("/grasp", files=_files(scene), data={"intrinsics": INTRINSICS, "gripper": custom}).json()
    assert body["sizes"]["source"] == "gripper" and body["gripper"]["plate_width_m"] == 0.015
    # Without intrinsics the gripper's metres cannot become pixels: the labels' sizes, and the answer says so.
    body = client.post("/grasp", files=_files(scene), data={"gripper": "rethink_electric"}).json()
    assert body["sizes"]["source"] == "labels" and "no intrinsics" in body["sizes"]["note"]


def test_objects_carry_a_mask_and_a_best_grasp_each(client: TestClient, scene) -> None:
    body = client.post("/grasp", files=_files(scene), data={"intrinsics": INTRINSICS}).json()
    objects = body["objects"]
    assert objects and objects[0]["label"] == 1
    for found in objects:
        png = base64.b64decode(found["mask_png_base64"])
        assert png[24] == 1  # IHDR's bit depth: one bit per pixel
        mask = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)
        assert mask.shape == scene.sample.frame.shape and int((mask > 0).sum()) == found["area_px"]
        x0, y0, x1, y1 = found["bbox"]
        assert x0 <= found["best"]["x"] <= x1 and y0 - 1 <= found["best"]["y"] <= y1
    assert body["best"] in [found["best"] for found in objects]
    chosen = next(found for found in objects if found["best"] == body["best"])
    assert chosen["pose"] == body["pose"] and all(found["pose"] is not None for found in objects)
    assert 0 <= body["best"]["probability"] <= 1 and 0 <= body["best"]["ranking_score"] <= 1
    one = client.post("/grasp", files=_files(scene), data={"intrinsics": INTRINSICS, "max_objects": "1"}).json()
    assert len(one["objects"]) == 1


@pytest.mark.parametrize(
    ("gripper", "code"),
    [
        ("no_such_gripper", "invalid_gripper"),
        ('{"max_opening_m": 0.08}', "invalid_gripper"),
        ('{"max_opening_m": 0.08, "plate_width_m": 0.02, "colour": 3}', "invalid_gripper"),
        ('{"max_opening_m": -0.08, "plate_width_m": 0.02}', "invalid_gripper"),
        ('{"max_opening_m": 80, "plate_width_m": 20}', "invalid_gripper"),
        ('{"max_opening_m": NaN, "plate_width_m": 0.02}', "invalid_gripper"),
        ('{"max_opening_m": 1e999, "plate_width_m": 0.02}', "invalid_gripper"),
        ('{"max_opening_m": "0.08", "plate_width_m": 0.02}', "invalid_gripper"),
        ('{"max_opening_m": true, "plate_width_m": 0.02}', "invalid_gripper"),
        ('{"max_opening_m": 0.05, "plate_width_m": 0.02, "min_opening_m": 0.06}', "invalid_gripper"),
        ("[0.08, 0.02]", "invalid_gripper"),
        ("{" * 5000, "invalid_gripper"),
        ('{"max_opening_m": 0.08, "plate_width_m": 0.02' + " " * 500 + "}", "invalid_gripper"),
    ],
)
def test_bad_grippers_get_a_422_naming_the_gripper(client: TestClient, scene, gripper: str, code: str) -> None:
    response = client.post("/grasp", files=_files(scene), data={"intrinsics": INTRINSICS, "gripper": gripper})
    assert response.status_code == 422, response.text
    assert response.json()["code"] == code and "gripper" in response.json()["detail"]


@pytest.mark.parametrize("max_objects", ["0", "11", "two", "1.5"])
def test_bad_max_objects_are_refused(client: TestClient, scene, max_objects: str) -> None:
    response = client.post("/grasp", files=_files(scene), data={"intrinsics": INTRINSICS, "max_objects": max_objects})
    assert response.status_code == 422 and response.json()["code"] == "invalid_request"
