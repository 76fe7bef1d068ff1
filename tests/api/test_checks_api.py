"""``POST /grasp`` answers each grasp's geometric checks and its re-centred rectangle (issue #32): every field
present and typed, and the checks that could not be made named with the reason."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.core.grasp_checks import CHECK_NAMES
from app.core.rectangles import angle_difference
from app.datasets.synthetic import SyntheticScene
from app.main import create_app

#: Every check the core makes (app/core/grasp_checks.py) is a field of the answer's ``checks``.
CHECK_FIELDS = CHECK_NAMES
#: Checks that may be null though made: no neighbour near, or no object point near a finger.
NULL_WHEN_NOTHING_NEAR = ("neighbour_clearance_m", "finger_volume_clearance_m", "hand_clearance_m")
#: How far the rectangle to execute was squared to the object's outline (null where it was not).
SQUARED_FIELDS = ("squared_turn_deg", "squared_shift_px")


@pytest.fixture(scope="module")
def client(served_store: Path):
    with TestClient(create_app(Settings(model_store_dir=served_store))) as test_client:
        yield test_client


def _files(scene: SyntheticScene) -> dict:
    rgb = cv2.imencode(".png", cv2.cvtColor(scene.sample.frame.rgb, cv2.COLOR_RGB2BGR))[1].tobytes()
    depth = cv2.imencode(".png", np.nan_to_num(scene.sample.frame.depth_m * 1000).astype(np.uint16))[1].tobytes()
    return {"rgb": ("rgb.png", rgb, "image/png"), "depth": ("depth.png", depth, "image/png")}


def _assert_typed(grasp: dict) -> None:
    checks = grasp["checks"]
    assert set(checks) == {*CHECK_FIELDS, *SQUARED_FIELDS, "vetoed", "approach", "skipped"}
    for name in CHECK_FIELDS:
        assert checks[name] is None or isinstance(checks[name], float), (name, checks[name])
        assert (checks[name] is None) == (name in checks["skipped"]) or name in NULL_WHEN_NOTHING_NEAR
    assert checks["vetoed"] is None or isinstance(checks["vetoed"], str)
    assert all(checks[name] is None or isinstance(checks[name], float) for name in SQUARED_FIELDS)
    assert (checks["squared_turn_deg"] is None) == (checks["squared_shift_px"] is None)
    assert all(isinstance(k, str) and isinstance(v, str) and v for k, v in checks["skipped"].items())
    recentred = grasp["recentred"]
    assert set(recentred) == {"x", "y", "angle_rad", "opening_px", "jaw_px", "corners"}
    assert np.asarray(recentred["corners"]).shape == (4, 2)
    turn_rad = np.radians(checks["squared_turn_deg"] or 0.0)
    assert abs(angle_difference(recentred["angle_rad"], grasp["angle_rad"] + turn_rad)) < 1e-6


def test_with_intrinsics_and_a_gripper_every_check_is_made(client: TestClient, served_scene: SyntheticScene) -> None:
    data = {"intrinsics": "kinect_v1", "gripper": "rethink_electric", "top_k": "4"}
    body = client.post("/grasp", files=_files(served_scene), data=data).json()
    for grasp in [body["best"], *body["grasps"]]:
        _assert_typed(grasp)
        checks = grasp["checks"]
        assert checks["approach"] in ("support_normal", "optical_axis")
        assert set(checks["skipped"]) <= {"neighbour_clearance_m", "hand_clearance_m"}
        assert "hand sizes" in checks["skipped"]["hand_clearance_m"]  # the preset gives none
        assert checks["width_m"] is not None and 0 < checks["width_m"] < 0.3
        assert checks["clearance_m"] is not None and checks["centre_offset_m"] is not None
        assert checks["edge_margin_m"] is not None and -0.05 < checks["edge_margin_m"] <= 0.05
        assert checks["across_offset_fraction"] is not None and checks["across_offset_fraction"] >= 0
    # The pose is the re-centred rectangle's: its pixel is where the pose projects.
    pose, best = body["pose"], body["best"]["recentred"]
    x, y, z = pose["position_m"]
    assert 525.0 * x / z + 319.5 == pytest.approx(best["x"], abs=0.5)
    assert 525.0 * y / z + 239.5 == pytest.approx(best["y"], abs=0.5)


def test_a_gripper_with_its_hand_gets_the_hands_clearance(client: TestClient, served_scene: SyntheticScene) -> None:
    hand = '"hand_length_m": 0.104, "hand_width_m": 0.066, "hand_above_tips_m": 0.054'
    gripper = '{"max_opening_m": 0.079, "plate_width_m": 0.008, "finger_depth_m": 0.075, ' + hand + "}"
    data = {"intrinsics": "kinect_v1", "gripper": gripper, "top_k": "4"}
    body = client.post("/grasp", files=_files(served_scene), data=data).json()
    assert body["gripper"]["hand_length_m"] == 0.104
    for grasp in [body["best"], *body["grasps"]]:
        _assert_typed(grasp)
        assert "hand_clearance_m" not in grasp["checks"]["skipped"]
        clearance = grasp["checks"]["hand_clearance_m"]
        assert clearance is None or isinstance(clearance, float)


@pytest.mark.parametrize(
    ("data", "skipped", "reason"),
    [
        pytest.param({}, {"clearance_m", "width_m", "centre_offset_m"}, "no intrinsics", id="no-intrinsics"),
        pytest.param(
            {"intrinsics": "kinect_v1"},
            {
                "clearance_m",
                "finger_volume_clearance_m",
                "hand_clearance_m",
                "edge_margin_m",
                "across_offset_fraction",
                "unseen_share",
            },
            "no gripper",
            id="no-gripper",
        ),
    ],
)
def test_skipped_checks_are_named_with_their_reason(
    client: TestClient, served_scene: SyntheticScene, data: dict, skipped: set, reason: str
) -> None:
    body = client.post("/grasp", files=_files(served_scene), data=data).json()
    for grasp in body["grasps"]:
        _assert_typed(grasp)
        named = grasp["checks"]["skipped"]
        assert skipped <= set(named) and all(reason in named[name] for name in skipped)
        assert grasp["checks"]["vetoed"] is None  # nothing is vetoed without a gripper


def test_no_answered_grasp_has_a_finger_in_an_object_in_3d(served_store: Path) -> None:
    """A tall box between two low ones it touches, seen at 30°: with ``GRASP_FINGER_VOLUME_VETO=true`` the
    answer's grasps keep the fingers' volumes clear, unless every candidate was vetoed and the answer says so."""
    from tests.core.test_finger_volume import merged_tall_box_scene

    frame, _, _ = merged_tall_box_scene()
    rgb = cv2.imencode(".png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))[1].tobytes()
    depth = cv2.imencode(".png", np.nan_to_num(frame.depth_m * 1000).astype(np.uint16))[1].tobytes()
    files = {"rgb": ("rgb.png", rgb, "image/png"), "depth": ("depth.png", depth, "image/png")}
    data = {"intrinsics": "kinect_v1", "gripper": "rethink_electric", "top_k": "5"}
    with TestClient(create_app(Settings(model_store_dir=served_store, finger_volume_veto=True))) as client:
        grasps = client.post("/grasp", files=files, data=data).json()["grasps"]
    for grasp in grasps:
        _assert_typed(grasp)
        volume, vetoed = grasp["checks"]["finger_volume_clearance_m"], grasp["checks"]["vetoed"]
        assert volume is None or volume >= 0 or vetoed is not None


def test_an_operator_can_turn_the_finger_volume_veto_off(served_store: Path) -> None:
    """``GRASP_FINGER_VOLUME_VETO`` (on by default) reaches the detector's checks."""
    with TestClient(create_app(Settings(model_store_dir=served_store))) as served:
        assert served.app.state.service.detector.config.checks.finger_volume_veto is True
    for enabled in (True, False):
        with TestClient(create_app(Settings(model_store_dir=served_store, finger_volume_veto=enabled))) as served:
            detector = served.app.state.service.detector
            assert detector is not None and detector.config.checks.finger_volume_veto is enabled


def test_an_operator_can_turn_the_unseen_veto_on_and_a_hidden_finger_is_then_vetoed(served_store: Path) -> None:
    """``GRASP_UNSEEN_VETO`` (off by default) reaches the detector's checks, and with it no answered grasp sends a
    finger into space another object hides, unless every candidate was vetoed. A box 6 cm high behind one 8 cm
    high, seen at 30°, split by ``separate_touching`` (one blob to the foreground)."""
    from tests.scene_geometry import Box, box_scene

    frame, _ = box_scene([Box((0.0, 0.05), (0.04, 0.03), 0.06), Box((0.0, -0.02), (0.12, 0.02), 0.08)], tilt_deg=30.0)
    rgb = cv2.imencode(".png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))[1].tobytes()
    depth = cv2.imencode(".png", np.nan_to_num(frame.depth_m * 1000).astype(np.uint16))[1].tobytes()
    files = {"rgb": ("rgb.png", rgb, "image/png"), "depth": ("depth.png", depth, "image/png")}
    data = {
        "intrinsics": "kinect_v1",
        "gripper": "rethink_electric",
        "top_k": "5",
        "max_objects": "2",
        "separate_touching": "true",
    }
    with TestClient(create_app(Settings(model_store_dir=served_store))) as served:
        assert served.app.state.service.detector.config.checks.unseen_veto is False
        reported = served.post("/grasp", files=files, data=data).json()
    with TestClient(create_app(Settings(model_store_dir=served_store, unseen_veto=True))) as served:
        assert served.app.state.service.detector.config.checks.unseen_veto is True
        vetoing = served.post("/grasp", files=files, data=data).json()
    assert len(reported["objects"]) == 2
    shares = [grasp["checks"]["unseen_share"] for grasp in reported["grasps"]]
    shares += [found["best"]["checks"]["unseen_share"] for found in reported["objects"]]
    assert all(isinstance(share, float) and 0.0 <= share <= 1.0 for share in shares)
    assert max(shares) > 0  # reported, not vetoed: the low box's best sends a finger behind the tall one
    for grasp in [*vetoing["grasps"], *(found["best"] for found in vetoing["objects"])]:
        _assert_typed(grasp)
        assert grasp["checks"]["unseen_share"] == 0.0 or grasp["checks"]["vetoed"] is not None


def test_the_across_offset_veto_is_on_by_default_and_an_operator_can_turn_it_off(served_store: Path) -> None:
    """``GRASP_ACROSS_OFFSET_VETO`` (on by default) reaches the detector's checks; with it, every answered grasp
    closes nearer its object's middle than sin 43.5° of the way to its end, unless every candidate was vetoed and
    the answer says so; turned off, this frame's answer has grasps beyond it."""
    from app.core.grasp_checks import ACROSS_OFFSET_LIMIT
    from tests.scene_geometry import Box, box_scene

    frame, _ = box_scene([Box((0.0, 0.0), (0.05, 0.16), 0.05)], tilt_deg=20.0)  # a long box: grasps along it
    rgb = cv2.imencode(".png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))[1].tobytes()
    depth = cv2.imencode(".png", np.nan_to_num(frame.depth_m * 1000).astype(np.uint16))[1].tobytes()
    files = {"rgb": ("rgb.png", rgb, "image/png"), "depth": ("depth.png", depth, "image/png")}
    data = {"intrinsics": "kinect_v1", "gripper": "rethink_electric", "top_k": "50"}
    with TestClient(create_app(Settings(model_store_dir=served_store, across_offset_veto=False))) as served:
        assert served.app.state.service.detector.config.checks.across_offset_veto is False
        reported = served.post("/grasp", files=files, data=data).json()["grasps"]
    assert max(grasp["checks"]["across_offset_fraction"] for grasp in reported) > ACROSS_OFFSET_LIMIT
    with TestClient(create_app(Settings(model_store_dir=served_store))) as served:
        assert served.app.state.service.detector.config.checks.across_offset_veto is True
        vetoing = served.post("/grasp", files=files, data=data).json()["grasps"]
    for grasp in vetoing:
        _assert_typed(grasp)
        fraction, vetoed = grasp["checks"]["across_offset_fraction"], grasp["checks"]["vetoed"]
        assert fraction <= ACROSS_OFFSET_LIMIT or vetoed is not None


def test_squaring_to_the_outline_is_off_by_default_and_an_operator_can_turn_it_on(served_store: Path) -> None:
    """``GRASP_SQUARE_TO_OUTLINE`` reaches the detector; on a box seen obliquely, the answer then holds squared
    grasps, each executable and turned as its checks say, and the ranked rectangles stay; off, none is squared."""
    from tests.scene_geometry import Box, box_scene

    frame, _ = box_scene([Box((0.0, 0.0), (0.04, 0.12), 0.06)], tilt_deg=20.0)
    rgb = cv2.imencode(".png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))[1].tobytes()
    depth = cv2.imencode(".png", np.nan_to_num(frame.depth_m * 1000).astype(np.uint16))[1].tobytes()
    files = {"rgb": ("rgb.png", rgb, "image/png"), "depth": ("depth.png", depth, "image/png")}
    data = {"intrinsics": "kinect_v1", "gripper": "rethink_electric", "top_k": "20"}
    answers = {}
    for on in (False, True):
        with TestClient(create_app(Settings(model_store_dir=served_store, square_to_outline=on))) as served:
            assert served.app.state.service.detector.config.square_to_outline is on
            answers[on] = served.post("/grasp", files=files, data=data).json()["grasps"]
    assert all(grasp["checks"]["squared_turn_deg"] is None for grasp in answers[False])
    squared = [grasp for grasp in answers[True] if grasp["checks"]["squared_turn_deg"] is not None]
    assert squared
    for grasp in answers[True]:
        _assert_typed(grasp)
        assert grasp["checks"]["vetoed"] is None
    # The same candidates are checked either way (a stage may order them otherwise, not choose others).
    ranked = {on: sorted((g["x"], g["y"], g["angle_rad"]) for g in answers[on]) for on in answers}
    assert ranked[True] == ranked[False]


@pytest.fixture(scope="module")
def staged_client(served_store: Path, tmp_path_factory: pytest.TempPathFactory):
    """The served model with an execution stage that wants central grasps (−4 per centimetre of offset)."""
    import dataclasses

    from app.core.execution_ranking import FEATURE_NAMES, ExecutionRanker
    from app.store import ModelStore

    model = ModelStore(served_store).load("grasp-forest").model
    weights, scales = np.zeros(len(FEATURE_NAMES)), np.ones(len(FEATURE_NAMES))
    weights[FEATURE_NAMES.index("centre_offset_m")], scales[FEATURE_NAMES.index("centre_offset_m")] = -4.0, 0.01
    stage = ExecutionRanker(weights=weights, bias=2.0, means=np.zeros(len(FEATURE_NAMES)), scales=scales)
    root = tmp_path_factory.mktemp("staged-store")
    ModelStore(root).publish("grasp-forest", dataclasses.replace(model, execution_ranker=stage), {"note": "staged"})
    with TestClient(create_app(Settings(model_store_dir=root))) as test_client:
        yield test_client


def test_the_execution_stage_orders_the_answer_when_it_has_metres(
    staged_client: TestClient, client: TestClient, served_scene: SyntheticScene
) -> None:
    data = {"intrinsics": "kinect_v1", "gripper": "rethink_electric", "top_k": "4"}
    staged = staged_client.post("/grasp", files=_files(served_scene), data=data).json()
    lifted = [g["execution_probability"] for g in staged["grasps"]]
    assert all(isinstance(p, float) and 0.0 <= p <= 1.0 for p in lifted) and lifted == sorted(lifted, reverse=True)
    assert staged["best"] == staged["grasps"][0]
    offsets = [g["checks"]["centre_offset_m"] for g in staged["grasps"]]
    assert offsets == sorted(offsets)
    plain = client.post("/grasp", files=_files(served_scene), data=data).json()  # the model without a stage
    assert all(g["execution_probability"] is None for g in plain["grasps"])
    without_metres = staged_client.post("/grasp", files=_files(served_scene), data={"top_k": "4"}).json()
    assert all(g["execution_probability"] is None for g in without_metres["grasps"])


def test_an_operator_can_turn_the_stage_off(served_store: Path, tmp_path_factory, served_scene: SyntheticScene) -> None:
    """``GRASP_EXECUTION_RANKING=false``: the forest's ranking answers even a model that has the stage."""
    import dataclasses

    from app.core.execution_ranking import FEATURE_NAMES, ExecutionRanker
    from app.store import ModelStore

    model = ModelStore(served_store).load("grasp-forest").model
    size = len(FEATURE_NAMES)
    stage = ExecutionRanker(weights=np.ones(size), bias=0.0, means=np.zeros(size), scales=np.ones(size))
    root = tmp_path_factory.mktemp("staged-off")
    ModelStore(root).publish("grasp-forest", dataclasses.replace(model, execution_ranker=stage), {"note": "staged"})
    data = {"intrinsics": "kinect_v1", "gripper": "rethink_electric", "top_k": "3"}
    for enabled in (True, False):
        with TestClient(create_app(Settings(model_store_dir=root, execution_ranking=enabled))) as test_client:
            grasps = test_client.post("/grasp", files=_files(served_scene), data=data).json()["grasps"]
        assert all((g["execution_probability"] is not None) == enabled for g in grasps)


def test_an_answer_reranker_puts_its_best_first_and_says_so(
    staged_client: TestClient, tmp_path: Path, served_scene: SyntheticScene
) -> None:
    """``GRASP_ANSWER_RERANKER``: the first answers re-ordered by the re-ranker's probability (here the widest
    first), ``answer_probability`` given for them and null for the others; a file it cannot read leaves the
    service not ready, saying why."""
    import json

    from app.core.answer_ranking import FEATURE_NAMES

    weights, scales = np.zeros(len(FEATURE_NAMES)), np.ones(len(FEATURE_NAMES))
    weights[FEATURE_NAMES.index("width_m")], scales[FEATURE_NAMES.index("width_m")] = 3.0, 0.01
    path = tmp_path / "reranker.json"
    body = {"features": list(FEATURE_NAMES), "weights": weights.tolist(), "means": [0.0] * len(FEATURE_NAMES),
            "scales": scales.tolist(), "bias": 0.0, "answers": 5}  # fmt: skip
    path.write_text(json.dumps(body))
    data = {"intrinsics": "kinect_v1", "gripper": "rethink_electric", "top_k": "8"}
    plain = staged_client.post("/grasp", files=_files(served_scene), data=data).json()
    assert all(g["answer_probability"] is None for g in plain["grasps"])
    store = staged_client.app.state.settings.model_store_dir
    with TestClient(create_app(Settings(model_store_dir=store, answer_reranker=path))) as test_client:
        reranked = test_client.post("/grasp", files=_files(served_scene), data=data).json()
    scored = [g["answer_probability"] for g in reranked["grasps"] if g["answer_probability"] is not None]
    assert len(scored) >= 2 and scored == sorted(scored, reverse=True)
    assert all(isinstance(p, float) and 0.0 <= p <= 1.0 for p in scored)
    assert reranked["best"] == reranked["grasps"][0] and reranked["best"]["answer_probability"] == scored[0]
    widths = [g["checks"]["width_m"] for g in reranked["grasps"][: len(scored)]]
    assert widths == sorted(widths, reverse=True)
    assert reranked["best"]["checks"]["width_m"] >= max(g["checks"]["width_m"] for g in plain["grasps"][:1])
    path.write_text(json.dumps({**body, "features": ["width_m"]}))
    with TestClient(create_app(Settings(model_store_dir=store, answer_reranker=path))) as test_client:
        ready = test_client.get("/ready")
    assert ready.status_code == 503 and "answer_reranker" in ready.text


def test_separate_touching_splits_two_touching_boxes_into_two_objects(client: TestClient) -> None:
    from tests.scene_geometry import Box, box_scene

    frame, _ = box_scene([Box((-0.021, 0.0), (0.04, 0.05), 0.08), Box((0.021, 0.0), (0.04, 0.05), 0.04)], tilt_deg=20.0)
    rgb = cv2.imencode(".png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))[1].tobytes()
    depth = cv2.imencode(".png", np.nan_to_num(frame.depth_m * 1000).astype(np.uint16))[1].tobytes()
    files = {"rgb": ("rgb.png", rgb, "image/png"), "depth": ("depth.png", depth, "image/png")}
    data = {"intrinsics": "kinect_v1", "gripper": "rethink_electric"}
    joined = client.post("/grasp", files=files, data=data).json()
    split = client.post("/grasp", files=files, data={**data, "separate_touching": "true"}).json()
    assert len(joined["objects"]) == 1
    assert "neighbour_clearance_m" in joined["best"]["checks"]["skipped"]
    assert len(split["objects"]) == 2
    # Each is checked against the other: the neighbour check is made, not skipped.
    assert "neighbour_clearance_m" not in split["best"]["checks"]["skipped"]


def test_an_all_vetoed_answer_splits_touching_objects_unless_the_operator_turns_the_fallback_off(
    tmp_path: Path,
) -> None:
    """By default (``GRASP_SPLIT_WHEN_ALL_VETOED``), a blob of two touching boxes whose every grasp the gripper
    cannot execute is split, and the answer, from the thin box, says so in ``touching_split``; turned off, the
    all-vetoed answer (the core test's model and scene, ``tests/core/test_touching.py``)."""
    import json

    from app.store import ModelStore
    from tests.core.test_touching import SIX_CM, THIN_AND_SQUARE
    from tests.factories import make_grasp_model
    from tests.scene_geometry import box_scene

    ModelStore(tmp_path).publish("grasp-forest", make_grasp_model(3, n_trees=8), {"note": "fallback test"})

    frame, _ = box_scene(THIN_AND_SQUARE)
    rgb = cv2.imencode(".png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))[1].tobytes()
    depth = cv2.imencode(".png", np.nan_to_num(frame.depth_m * 1000).astype(np.uint16))[1].tobytes()
    files = {"rgb": ("rgb.png", rgb, "image/png"), "depth": ("depth.png", depth, "image/png")}
    six_cm = {k: v for k, v in SIX_CM.as_dict().items() if k != "name" and v is not None}
    data = {"intrinsics": "kinect_v1", "gripper": json.dumps(six_cm), "top_k": "3"}
    with TestClient(create_app(Settings(model_store_dir=tmp_path, split_when_all_vetoed=False))) as client:
        plain = client.post("/grasp", files=files, data=data).json()
    assert plain["touching_split"] == "none" and len(plain["objects"]) == 1
    assert all(g["checks"]["vetoed"] for g in plain["grasps"])
    with TestClient(create_app(Settings(model_store_dir=tmp_path))) as fallback:
        split = fallback.post("/grasp", files=files, data=data).json()
        requested = fallback.post("/grasp", files=files, data={**data, "separate_touching": "true"}).json()
    assert split["touching_split"] == "fallback" and len(split["objects"]) == 2
    assert all(g["checks"]["vetoed"] is None for g in split["grasps"])
    assert requested["touching_split"] == "requested"


def test_piece_profiles_are_off_by_default_and_an_operator_can_turn_them_on(
    served_store: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``GRASP_PIECE_PROFILES`` (off until its study) reaches the detector's checks from the environment."""
    with TestClient(create_app(Settings(model_store_dir=served_store))) as served:
        assert served.app.state.service.detector.config.checks.piece_profiles is False
    monkeypatch.setenv("GRASP_PIECE_PROFILES", "true")
    with TestClient(create_app(Settings(model_store_dir=served_store))) as served:
        assert served.app.state.service.detector.config.checks.piece_profiles is True
