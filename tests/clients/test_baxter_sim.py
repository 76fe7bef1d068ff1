"""The simulated Baxter, run in its own venv (``.venv-sim``: robosuite needs numpy < 2) through a subprocess: one
seeded scene's camera facts and one grasp at the object's true pose (``clients.baxter_sim.selfcheck``, ~10 s),
and one seed collected as a dataset against the service on its default model (``clients.baxter_sim.collect``,
~25 s). Skipped, with the reason, where ``make .venv-sim/.installed`` could not build that venv."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

from app.datasets.cornell import CornellDataset

#: The outcome causes (clients/baxter_sim/grasping.py, which imports robosuite's scene: not importable here).
CAUSES = {"success", "no_detection", "unreachable", "collision", "slip", "miss", "no_depth"}

REPO = Path(__file__).resolve().parents[2]
SIM_PYTHON = REPO / ".venv-sim" / "bin" / "python"


def _run_in_sim_venv(*args: str, timeout_s: float = 120) -> subprocess.CompletedProcess:
    """``python -m args…`` in the sim's venv; skips (with the reason) where there is none or it cannot render."""
    if not (REPO / ".venv-sim" / ".installed").exists():
        pytest.skip(f"no sim venv at {SIM_PYTHON.parent.parent} (make .venv-sim/.installed builds it; it needs PyPI)")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["MUJOCO_GL"] = "egl"
    command = [str(SIM_PYTHON), "-m", *args]
    done = subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout_s, check=False)
    if done.returncode != 0 and "EGL" in done.stderr:
        pytest.skip(f"the sim venv cannot render headless here: {done.stderr.strip().splitlines()[-1]}")
    assert done.returncode == 0, done.stderr[-3000:]
    return done


@pytest.fixture(scope="module")
def selfcheck() -> dict:
    done = _run_in_sim_venv("clients.baxter_sim.selfcheck", "--seed", "1003")
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_frame_is_rgb_and_metric_depth(selfcheck: dict) -> None:
    assert selfcheck["rgb_shape"] == [480, 640, 3]
    assert (selfcheck["rgb_dtype"], selfcheck["depth_dtype"]) == ("uint8", "float32")
    fx, fy, cx, cy = selfcheck["intrinsics"]
    assert fx == pytest.approx(240 / 0.41421356, rel=1e-6) and fx == fy
    assert (cx, cy) == (319.5, 239.5)
    assert selfcheck["table_z_median_error_m"] < 0.002  # the table back-projects to its true height


def test_object_projects_onto_its_mask(selfcheck: dict) -> None:
    """intrinsics and camera_to_base together: the object's world position lands in its segmentation mask."""
    assert selfcheck["mask_pixels"] > 100
    assert selfcheck["projected_inside_mask"]
    assert selfcheck["projection_error_px"] < 4.0


def test_base_frame_and_parked_arms(selfcheck: dict) -> None:
    assert selfcheck["base_in_world"] == pytest.approx([-0.66, 0.0, 0.924], abs=1e-3)
    assert selfcheck["robot_pixels_in_view"] == 0


def test_a_grasp_at_the_true_pose_lifts_the_object(selfcheck: dict) -> None:
    outcome = selfcheck["outcome"]
    assert outcome["cause"] == "success", outcome
    assert outcome["lift_m"] >= 0.10


def test_the_fingers_span_what_the_robot_client_says_they_do(selfcheck: dict) -> None:
    """The scene's default ranges (each finger's actuator ranged as its own joint): the pads' span, open and
    closed, is what the client sends by default (``GRIPPER``, ``SIM_GRIPPER_JOINT_RANGES``), about the
    ``rethink_electric`` preset's: Baxter's electric gripper."""
    from app.core.gripper import Gripper
    from clients.robot_client import GRIPPER, SIM_GRIPPER_JOINT_RANGES

    sim = json.loads(SIM_GRIPPER_JOINT_RANGES)
    assert GRIPPER == SIM_GRIPPER_JOINT_RANGES
    assert selfcheck["pad_span_m"]["open"] == pytest.approx(sim["max_opening_m"], abs=0.001)
    assert selfcheck["pad_span_m"]["closed"] == pytest.approx(sim["min_opening_m"], abs=0.001)
    assert Gripper.preset("rethink_electric").max_opening_m == pytest.approx(selfcheck["pad_span_m"]["open"], abs=0.002)


def test_the_fingers_ranges_switch_on_one_scene_and_back(selfcheck: dict) -> None:
    """``BaxterScene.fingers_use`` (``studies/paired_states.py --b-finger-ranges``): on the default (the joints')
    ranges, robosuite's open the pads only as far as ``SIM_GRIPPER`` says, and switched back they open as
    ``SIM_GRIPPER_JOINT_RANGES`` says again."""
    from clients.robot_client import SIM_GRIPPER, SIM_GRIPPER_JOINT_RANGES

    switched = selfcheck["pad_span_switched_m"]
    assert switched["ranges"] == "robosuite"
    assert switched["open"] == pytest.approx(json.loads(SIM_GRIPPER)["max_opening_m"], abs=0.001)
    assert switched["open_back"] == pytest.approx(json.loads(SIM_GRIPPER_JOINT_RANGES)["max_opening_m"], abs=0.001)


def test_the_fingers_go_to_a_width_they_are_given(selfcheck: dict) -> None:
    """``BaxterScene.preshape`` (a robot opening to its grasp, not fully): the pads stand the width asked for, to
    within 2 mm, between the span's ends."""
    preshaped = selfcheck["pad_span_preshaped_m"]
    assert preshaped["span"] == pytest.approx(preshaped["asked"], abs=0.002)
    assert selfcheck["pad_span_m"]["closed"] + 0.01 < preshaped["span"] < selfcheck["pad_span_m"]["open"] - 0.01


def test_the_corrected_tracking_reaches_a_target_robosuites_controller_alone_stops_short_of(selfcheck: dict) -> None:
    """``--arm-tracking corrected`` (``reports/studies/arm_tracking/``): across the table near its midline the OSC
    alone settles more than a centimetre short of a pre-grasp; with the outer loop the grip site ends within the
    settle's stop (5 mm)."""
    errors = selfcheck["far_reach_error_m"]
    assert errors["osc"] > 0.01
    assert errors["corrected"] < 0.005


def test_fingers_as_robosuite_ranges_them_span_what_the_client_says() -> None:
    """``--finger-ranges robosuite`` (the default model's tries were made so): each finger's actuator has the other
    finger's control range, the pads open less than Baxter's electric gripper does (``SIM_GRIPPER``, not the
    ``rethink_electric`` preset), and a grasp at the true pose still lifts."""
    from app.core.gripper import Gripper
    from clients.robot_client import SIM_GRIPPER, SIM_GRIPPER_JOINT_RANGES

    done = _run_in_sim_venv("clients.baxter_sim.selfcheck", "--seed", "1003", "--finger-ranges", "robosuite")
    check = json.loads(done.stdout.strip().splitlines()[-1])
    sim = json.loads(SIM_GRIPPER)
    assert check["pad_span_m"]["open"] == pytest.approx(sim["max_opening_m"], abs=0.001)
    assert check["pad_span_m"]["closed"] == pytest.approx(sim["min_opening_m"], abs=0.001)
    assert json.loads(SIM_GRIPPER_JOINT_RANGES)["max_opening_m"] - check["pad_span_m"]["open"] > 0.015
    assert Gripper.preset("rethink_electric").max_opening_m - check["pad_span_m"]["open"] > 0.015
    assert check["outcome"]["cause"] == "success", check["outcome"]


def test_one_collected_seed_reads_back_as_a_labelled_frame(tmp_path: Path) -> None:
    """The real loop: the service on its default model, the sim trying 2 rectangles of seed 1200, the folder read
    by the training job's Cornell reader with every tried rectangle in ``cpos`` or ``cneg``."""
    if not (REPO / ".venv" / "bin" / "uvicorn").exists():
        pytest.skip("--spawn-service needs the service's venv (.venv)")
    _run_in_sim_venv(
        "clients.baxter_sim.collect", "--spawn-service", "--seed", "1200", "--episodes", "1", "--tries", "2",
        "--out", str(tmp_path), timeout_s=240,
    )  # fmt: skip
    trials = json.loads((tmp_path / "pcd1200.json").read_text())["trials"]
    assert 1 <= len(trials) <= 2
    assert all(t["cause"] in CAUSES for t in trials)
    sample = CornellDataset(tmp_path).load("pcd1200")
    assert sample.dataset == "baxter-sim"
    assert (len(sample.positives), len(sample.negatives)) == (
        sum(t["cause"] == "success" for t in trials),
        sum(t["cause"] != "success" for t in trials),
    )
    description = json.loads((tmp_path / "dataset.json").read_text())
    assert description["name"] == "baxter-sim" and description["seeds"] == [1200]


def test_the_paired_states_restore_gives_the_next_capture_the_scene_it_saved() -> None:
    """``studies/paired_states.py``'s ``SavedState``: a grasp executed, then the state restored, and the capture
    after it is the capture before it, pixel for pixel, with every object where it was. Restoring only MuJoCo's
    integration state and recomputing the rest (as before ``reports/studies/floor_sent/``) differs here: a step
    leaves the rest one step behind, and a settling object is drawn elsewhere."""
    done = _run_in_sim_venv("studies.restore_check", "1100")
    check = json.loads(done.stdout.strip().splitlines()[-1])
    assert check["cause"] in CAUSES
    assert check["rgb_pixels_differing"] == 0
    assert check["depth_max_difference_m"] == 0.0 and check["positions_max_difference_m"] == 0.0
