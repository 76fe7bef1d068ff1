"""The simulated Baxter, run in its own venv (``.venv-sim``: robosuite needs numpy < 2) through a subprocess: one
seeded scene's camera facts and one grasp at the object's true pose (``clients.baxter_sim.selfcheck``, ~10 s).
Skipped, with the reason, where ``make .venv-sim/.installed`` could not build that venv."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SIM_PYTHON = REPO / ".venv-sim" / "bin" / "python"


@pytest.fixture(scope="module")
def selfcheck() -> dict:
    if not (REPO / ".venv-sim" / ".installed").exists():
        pytest.skip(f"no sim venv at {SIM_PYTHON.parent.parent} (make .venv-sim/.installed builds it; it needs PyPI)")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["MUJOCO_GL"] = "egl"
    done = subprocess.run(
        [str(SIM_PYTHON), "-m", "clients.baxter_sim.selfcheck", "--seed", "1003"],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    if done.returncode != 0 and "EGL" in done.stderr:
        pytest.skip(f"the sim venv cannot render headless here: {done.stderr.strip().splitlines()[-1]}")
    assert done.returncode == 0, done.stderr[-3000:]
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
