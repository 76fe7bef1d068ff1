"""Physics trials of synthetic labels (:mod:`clients.baxter_sim.label_trials`): which frames and labels it reads and
draws, the grasp moved with the object into the robot's base frame, the summary's arithmetic; and, in the sim's
venv, one positive label on a box of known size executed and lifted (skipped where that venv is missing)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from clients.baxter_sim.label_trials import TABLE_XY_M, draw_labels, placed, read_frames, summarise, to_base
from clients.baxter_sim.objects import COMPOSITE, ObjectSpec, Piece
from tests.clients.test_clutter_sim import _in_sim_venv, _last_json

BOX = [{"kind": "box", "size": [0.02, 0.03, 0.025], "pos": [0.0, 0.0, 0.0], "quat_wxyz": [1.0, 0.0, 0.0, 0.0]}]
#: A positive across the box's 4 cm side at its middle height, and a negative along its 6 cm side.
WORLD = {
    "columns": ["x_m", "y_m", "z_m", "axis_x", "axis_y", "axis_z", "width_m"],
    "positives": [[0.05, -0.02, 0.025, 1.0, 0.0, 0.0, 0.04]],
    "negatives": [[0.05, -0.02, 0.025, 0.0, 1.0, 0.0, 0.06]],
}


def _object(primitives, object_id: str = "shape-box-4x6x5cm") -> dict:
    pose = {"position_m": [0.05, -0.02, 0.025], "quat_wxyz": [1.0, 0.0, 0.0, 0.0]}
    return {
        "object_id": object_id,
        "source": "shapes",
        "mass_kg": 0.1,
        "friction": 0.9,
        **pose,
        "primitives": primitives,
    }


def write_folder(root: Path, frames: dict[str, dict]) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / "dataset.json").write_text(json.dumps({"name": "synth", "synthetic": True}))
    for sample, meta in frames.items():
        (root / f"{sample}scene.json").write_text(json.dumps({"sample": sample, **meta}))
    return root


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    return write_folder(
        tmp_path / "synth",
        {
            "pcd100000": {"objects": [_object(BOX)], "labels_world": WORLD},
            "pcd100001": {"objects": [_object(None, "pybullet-042-s07")], "labels_world": WORLD},  # a mesh
            "pcd100002": {"objects": [_object(BOX), _object(BOX)], "labels_world": WORLD},  # two objects
            "pcd100003": {"objects": [_object(BOX)]},  # written before labels carried their world grasps
        },
    )


def test_only_frames_of_one_object_of_primitives_with_world_grasps_are_read(folder: Path) -> None:
    (frame,) = read_frames(folder)
    assert (frame.sample, frame.object_id) == ("pcd100000", "shape-box-4x6x5cm")
    assert frame.spec == ObjectSpec(COMPOSITE, pieces=(Piece("box", (0.02, 0.03, 0.025), (0, 0, 0), (1, 0, 0, 0)),),
                                    mass_kg=0.1, friction=0.9)  # fmt: skip
    assert frame.grasps["positive"].shape == (1, 7) and frame.grasps["negative"].shape == (1, 7)


def test_a_folder_that_is_not_synthetic_is_refused(tmp_path: Path) -> None:
    (tmp_path / "dataset.json").write_text(json.dumps({"name": "cornell"}))
    with pytest.raises(ValueError, match="not a synthetic dataset"):
        read_frames(tmp_path)


def test_labels_are_drawn_by_seed_without_replacement(tmp_path: Path) -> None:
    many = {"positives": [[0.0, 0.0, 0.02, 1, 0, 0, 0.04]] * 5, "negatives": [[0.0, 0.0, 0.02, 0, 1, 0, 0.06]] * 3}
    root = write_folder(tmp_path, {f"pcd10000{k}": {"objects": [_object(BOX)], "labels_world": many} for k in range(4)})
    frames = read_frames(root)
    drawn = draw_labels(frames, 7, 50, seed=3)
    assert drawn == draw_labels(frames, 7, 50, seed=3) and drawn != draw_labels(frames, 7, 50, seed=4)
    assert len(set(drawn)) == len(drawn)
    assert sum(kind == "positive" for _, kind, _ in drawn) == 7
    assert sum(kind == "negative" for _, kind, _ in drawn) == 12  # all there are


def test_the_grasp_moves_with_the_object_into_the_base_frame(folder: Path) -> None:
    (frame,) = read_frames(folder)
    position, point, axis = placed(frame, frame.grasps["positive"][0], table_top_z=0.8)
    assert position == pytest.approx([TABLE_XY_M[0], TABLE_XY_M[1], 0.825])
    assert point - position == pytest.approx(np.zeros(3))  # the grasp at the box's centre stays there
    base_to_world = np.eye(4)
    base_to_world[:3, 3] = [-0.5, 0.1, 0.0]
    base_to_world[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # base x is world y
    pose = to_base(base_to_world, point, axis)
    assert base_to_world[:3, :3] @ pose.position_m + base_to_world[:3, 3] == pytest.approx(point)
    assert pose.closing_axis == pytest.approx([0.0, -1.0, 0.0])


def test_the_summary_counts_precision_and_leaves_the_unreachable_out(folder: Path) -> None:
    frames = read_frames(folder)
    trial = {"sample": "pcd100000", "object_id": "shape-box-4x6x5cm"}
    trials = [
        {**trial, "label": "positive", "cause": "success"},
        {**trial, "label": "positive", "cause": "success"},
        {**trial, "label": "positive", "cause": "slip"},
        {**trial, "label": "positive", "cause": "unreachable"},
        {**trial, "label": "negative", "cause": "success"},
        {**trial, "label": "negative", "cause": "miss"},
    ]
    summary = summarise(trials, frames)
    assert (summary["positives_tried"], summary["positives_lifted"], summary["unreachable"]) == (3, 2, 1)
    assert summary["precision"] == pytest.approx(2 / 3)
    assert summary["negative_lift_rate"] == pytest.approx(0.5)
    # One positive and one negative label in the frame: recall = (2/3) / (2/3 + 1/2).
    assert summary["recall_implied"] == pytest.approx((2 / 3) / (2 / 3 + 0.5))
    assert summary["failures_of_positives"] == {"slip": 1, "success": 2}
    low, high = summary["precision_95ci_wilson"]
    assert low < 2 / 3 < high


def test_a_positive_label_on_a_box_is_lifted_in_the_simulator(folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "trials"
    done = _in_sim_venv(
        "-m", "clients.baxter_sim.label_trials", "--dataset", str(folder), "--positives", "1", "--negatives", "0",
        "--out", str(out), timeout_s=300,
    )  # fmt: skip
    shown = _last_json(done)
    assert (shown["positives_tried"], shown["positives_lifted"], shown["unreachable"]) == (1, 1, 0)
    (trial,) = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    assert (trial["sample"], trial["label"], trial["cause"]) == ("pcd100000", "positive", "success")
