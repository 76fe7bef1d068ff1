"""The shipped default model over HTTP on real Cornell frames, uploaded as a Cornell user would."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.core.grasp_checks import ACROSS_OFFSET_LIMIT, CheckConfig
from app.core.metrics import CORNELL_METRIC
from app.core.rectangles import rectangles_to_array
from app.datasets.cornell import CornellDataset
from app.main import create_app

SHIPPED_STORE = Path(__file__).resolve().parents[2] / "model_store"
FRAMES = ("pcd0100", "pcd0111", "pcd0122", "pcd0133", "pcd0144", "pcd0155", "pcd0166")


@pytest.mark.real_data
def test_shipped_model_answers_cornell_frames(cornell_dir: Path) -> None:
    """The default model was trained on these 70 images, so this checks the service end to end (upload, decode
    of the range TIFF, search, pose), not generalisation — ``python -m app.training.evaluate --folds 5`` does."""
    dataset = CornellDataset(cornell_dir)
    correct = 0
    with TestClient(create_app(Settings(model_store_dir=SHIPPED_STORE))) as client:
        assert client.get("/ready").status_code == 200, client.get("/ready").text
        for sample_id in FRAMES:
            files = {
                "rgb": ("r.png", (cornell_dir / f"{sample_id}r.png").read_bytes(), "image/png"),
                "depth": ("d.tiff", (cornell_dir / f"{sample_id}d.tiff").read_bytes(), "image/tiff"),
            }
            response = client.post("/grasp", files=files, data={"intrinsics": "kinect_v1", "depth_kind": "range"})
            assert response.status_code == 200, response.text
            body = response.json()
            best = body["best"]
            params = np.array([best["x"], best["y"], best["angle_rad"], best["opening_px"], best["jaw_px"]])
            truths = rectangles_to_array(dataset.load(sample_id).positives)
            correct += bool(CORNELL_METRIC.match_matrix(params, truths).any())
            assert 0.3 < body["pose"]["position_m"][2] < 1.8  # Cornell's camera z range
            assert 0.0 < body["pose"]["opening_m"] < 0.2
    assert correct >= 6, f"{correct} of {len(FRAMES)} correct"


@pytest.mark.real_data
@pytest.mark.parametrize("gripper", ["rethink_electric", "robotiq_2f85"])
def test_a_grippers_grasps_never_open_wider_than_it(cornell_dir: Path, gripper: str) -> None:
    """On pcd0100 Baxter's gripper was once told to open wider than it can: the sizes were converted at the
    object's median depth, the pose measured them at the grasp's own, farther away."""
    files = {
        "rgb": ("r.png", (cornell_dir / "pcd0100r.png").read_bytes(), "image/png"),
        "depth": ("d.tiff", (cornell_dir / "pcd0100d.tiff").read_bytes(), "image/tiff"),
    }
    data = {"intrinsics": "kinect_v1", "depth_kind": "range", "gripper": gripper}
    with TestClient(create_app(Settings(model_store_dir=SHIPPED_STORE))) as client:
        body = client.post("/grasp", files=files, data=data).json()
    assert body["sizes"]["source"] == "gripper"
    assert 0.0 < body["pose"]["opening_m"] <= body["gripper"]["max_opening_m"] * 1.001


@pytest.mark.real_data
def test_the_shipped_default_orders_by_its_execution_stage_with_a_gripper(cornell_dir: Path) -> None:
    """The default has an execution stage (issue #32): with a gripper and intrinsics its grasps carry the stage's
    P(lifted), best first; without a gripper the forest's ranking answers and the field is null."""
    files = {
        "rgb": ("r.png", (cornell_dir / "pcd0111r.png").read_bytes(), "image/png"),
        "depth": ("d.tiff", (cornell_dir / "pcd0111d.tiff").read_bytes(), "image/tiff"),
    }
    data = {"intrinsics": "kinect_v1", "depth_kind": "range", "top_k": "5"}
    with TestClient(create_app(Settings(model_store_dir=SHIPPED_STORE))) as client:
        staged = client.post("/grasp", files=files, data={**data, "gripper": "rethink_electric"}).json()
        plain = client.post("/grasp", files=files, data=data).json()
    lifted = [g["execution_probability"] for g in staged["grasps"]]
    assert all(isinstance(p, float) and 0.0 < p < 1.0 for p in lifted) and lifted == sorted(lifted, reverse=True)
    assert all(g["execution_probability"] is None for g in plain["grasps"])
    scores = [g["ranking_score"] for g in plain["grasps"]]
    assert scores == sorted(scores, reverse=True)


@pytest.mark.real_data
def test_every_check_is_made_and_physically_consistent_on_real_frames(cornell_dir: Path) -> None:
    """With Baxter's gripper on real Cornell frames (one object on a table each) every check of every answered
    grasp is made: the table gives the support plane, the width fits the gripper's span, the fingers' clearances
    are not negative (an answered grasp is not vetoed), the grasp is nearer the object's middle than the veto's
    limit, and with no other object nothing hides a finger. One frame, the sunglasses of pcd0155, has every
    candidate vetoed: its one executable grasp before the across-offset veto closed beside the thin frame (its
    centre line outside the object's extent, a fraction above 1), and the answer says why for each."""
    gripper_m = {"max_opening_m": 0.079, "min_opening_m": 0.0145}
    margin_m = CheckConfig().width_margin_m
    data = {"intrinsics": "kinect_v1", "depth_kind": "range", "gripper": "rethink_electric", "top_k": "5"}
    all_vetoed = []
    with TestClient(create_app(Settings(model_store_dir=SHIPPED_STORE))) as client:
        for sample_id in FRAMES:
            files = {
                "rgb": ("r.png", (cornell_dir / f"{sample_id}r.png").read_bytes(), "image/png"),
                "depth": ("d.tiff", (cornell_dir / f"{sample_id}d.tiff").read_bytes(), "image/tiff"),
            }
            body = client.post("/grasp", files=files, data=data).json()
            if body["objects"][0]["all_vetoed"]:
                all_vetoed.append(sample_id)
                assert body["grasps"] and all(grasp["checks"]["vetoed"] for grasp in body["grasps"]), sample_id
                continue
            for grasp in body["grasps"]:
                checks = grasp["checks"]
                assert checks["approach"] == "support_normal", sample_id
                assert set(checks["skipped"]) <= {"neighbour_clearance_m", "hand_clearance_m"}, (
                    sample_id,
                    checks["skipped"],
                )
                assert checks["vetoed"] is None, (sample_id, checks["vetoed"])
                width = checks["width_m"]
                assert gripper_m["min_opening_m"] <= width <= gripper_m["max_opening_m"] - 2 * margin_m, sample_id
                assert 0.0 <= checks["antipodal_deg"] <= 90.0
                assert 0.0 <= checks["centre_offset_m"] < 0.5
                for clearance in (checks["clearance_m"], checks["finger_volume_clearance_m"]):
                    assert clearance is None or clearance >= 0.0, (sample_id, checks)
                assert checks["edge_margin_m"] is None or abs(checks["edge_margin_m"]) <= 0.05
                fraction = checks["across_offset_fraction"]
                assert (fraction is None) == (checks["edge_margin_m"] is None), (sample_id, checks)
                assert fraction is None or 0.0 <= fraction <= ACROSS_OFFSET_LIMIT, (sample_id, checks)
                assert 0.0 <= checks["unseen_share"] <= 1.0
                if "neighbour_clearance_m" in checks["skipped"]:  # one object in the frame: none to hide a finger
                    assert checks["unseen_share"] == 0.0, sample_id
    assert all_vetoed == ["pcd0155"]
