"""Collecting simulated trials as a dataset, without a simulator: a fake scene whose table frame holds one raised
block, and the service behind ``httpx.MockTransport``. What the collector writes must read back through the
project's own Cornell reader as the trials labelled it."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import numpy as np
import pytest

from app.datasets.cornell import CornellDataset
from app.training.samples import load_samples
from clients.baxter_sim.collect import MIN_SEED, check_seeds, collect, distinct, object_id, spread
from clients.grasp_client import GraspClient, RetryPolicy
from clients.grasp_results import Grasp
from clients.grasp_selection import MAX_OPENING_M, TableView, as_drawn
from tests.clients.test_robot_client import Outcome
from tests.clients.test_robot_client import answer as robot_answer

H, W = 48, 64
INTRINSICS = (60.0, 60.0, 31.5, 23.5)
#: The camera 1 m above the base origin looking straight down (optical z = base −z, optical y = base −y).
CAMERA_TO_BASE = np.array([[1.0, 0, 0, 0], [0, -1.0, 0, 0], [0, 0, -1.0, 1.0], [0, 0, 0, 1.0]])
BLOCK = (slice(18, 30), slice(26, 38))  # rows, columns of the block's top; 5 cm above the table


def depth_frame() -> np.ndarray:
    depth = np.full((H, W), 0.80, np.float32)
    depth[BLOCK] = 0.75
    return depth


def rectangle(x: float, y: float, angle_deg: float, probability: float) -> dict:
    angle = np.radians(angle_deg)
    along, across = np.array([np.cos(angle), np.sin(angle)]), np.array([-np.sin(angle), np.cos(angle)])
    half_open, half_jaw = 8.0, 2.0
    centre = np.array([x, y])
    corners = [
        centre - half_open * along - half_jaw * across,
        centre + half_open * along - half_jaw * across,
        centre + half_open * along + half_jaw * across,
        centre - half_open * along + half_jaw * across,
    ]
    return {
        "x": x,
        "y": y,
        "angle_rad": float(angle),
        "opening_px": 16.0,
        "jaw_px": 4.0,
        "corners": np.round(corners, 3).tolist(),
        "probability": probability,
    }


#: On the block (twice, nudged: one grasp), on the block at another angle, and beside the block on the table.
RECTANGLES = [
    rectangle(32.0, 24.0, 0.0, 0.70),
    rectangle(33.0, 24.5, 5.0, 0.69),
    rectangle(32.0, 24.0, 90.0, 0.60),
    rectangle(10.0, 40.0, 0.0, 0.50),
]


def answer() -> dict:
    """The robot client's test answer, with these rectangles and no pose (the collector computes its own)."""
    return {**robot_answer(pose=False), "best": RECTANGLES[0], "grasps": RECTANGLES}


@dataclass
class Spec:
    kind: str
    size: list[float] | None = None

    def to_json(self) -> dict:
        return {"kind": self.kind, "size": self.size}


@dataclass
class BlockScene:
    """Lifts whatever grasp is centred over the block (base x, y within 7 cm of its middle), misses the rest."""

    kind: str = "milk"
    resets: list[int] = field(default_factory=list)
    executed: list[np.ndarray] = field(default_factory=list)

    def reset(self, seed: int) -> Spec:
        self.resets.append(seed)
        return Spec(self.kind, None if self.kind == "milk" else [0.02, 0.02, 0.02])

    def capture(self):
        return np.full((H, W, 3), 200, np.uint8), depth_frame(), INTRINSICS, CAMERA_TO_BASE

    def execute(self, pose_base, opening_m: float) -> Outcome:
        assert opening_m == MAX_OPENING_M  # tried as drawn: fully open
        self.executed.append(np.asarray(pose_base.position_m))
        over_block = np.linalg.norm(np.asarray(pose_base.position_m)[:2] - [0.0, 0.0]) < 0.07
        return Outcome("success" if over_block else "miss")


def service() -> GraspClient:
    http = httpx.Client(transport=httpx.MockTransport(lambda request: httpx.Response(200, json=answer())))
    return GraspClient("http://grasp.test", http=http, retry=RetryPolicy(attempts=1), sleep=lambda _: None)


def _sorted(corners) -> np.ndarray:
    """Corners as a set (the reader may start the rectangle at another corner)."""
    points = np.asarray(corners, dtype=np.float64)
    return points[np.lexsort((points[:, 1], points[:, 0]))]


def test_distinct_drops_a_nudged_copy_of_a_taken_rectangle() -> None:
    grasps = [Grasp.from_json(r) for r in RECTANGLES]
    assert distinct(grasps, tries=10) == [0, 2, 3]
    assert distinct(grasps, tries=2) == [0, 2]


def test_object_ids_keep_a_mesh_object_one_object_across_seeds() -> None:
    assert object_id(Spec("milk"), 2000) == object_id(Spec("milk"), 2001) == "milk"
    assert object_id(Spec("box", [0.02, 0.02, 0.02]), 2000) == "box-2000"


def test_as_drawn_stands_on_the_block_top_with_the_gripper_open() -> None:
    view = TableView.from_capture(depth_frame(), INTRINSICS, CAMERA_TO_BASE)
    on_block = as_drawn(view, Grasp.from_json(RECTANGLES[0]))
    beside = as_drawn(view, Grasp.from_json(RECTANGLES[3]))
    assert on_block is not None and beside is not None
    np.testing.assert_allclose(on_block.position_m[2], 0.25, atol=1e-3)  # the block's top: 1 − 0.75 m
    np.testing.assert_allclose(beside.position_m[2], 0.20, atol=1e-3)  # the table seen at its centre
    np.testing.assert_allclose(on_block.closing_axis, [1.0, 0.0, 0.0], atol=1e-6)  # image x = base x
    assert on_block.opening_m == MAX_OPENING_M


@pytest.mark.parametrize("seeds", [[0], [1039], [MIN_SEED - 1], [10_000]])
def test_seeds_that_would_meet_cornell_or_the_evaluation_are_refused(seeds: list[int]) -> None:
    with pytest.raises(ValueError, match="collection seeds"):
        check_seeds(seeds)


def test_trials_become_a_dataset_the_cornell_reader_reads(tmp_path: Path) -> None:
    scene = BlockScene()
    counts = collect(scene, service(), [2000, 2001], tmp_path, tries=5, provenance={"note": "test"})
    # Per seed: one reset before the capture, one before each of the 3 distinct rectangles.
    assert scene.resets == [2000] * 4 + [2001] * 4
    assert counts["frames"] == 2 and counts["tried"] == 6 and counts["lifted"] == 4
    assert counts["by_kind"] == {"milk": {"frames": 2, "tried": 6, "lifted": 4}}

    description = json.loads((tmp_path / "dataset.json").read_text())
    assert description["name"] == "baxter-sim" and description["depth_kind"] == "z" and description["trial_labels"]
    assert description["seeds"] == [2000, 2001] and description["note"] == "test"
    dataset = CornellDataset(tmp_path)
    assert dataset.sample_ids == ["pcd2000", "pcd2001"]
    assert dataset.intrinsics is not None and dataset.intrinsics.fx == INTRINSICS[0]
    sample = dataset.load("pcd2000")
    assert sample.dataset == "baxter-sim" and sample.object_id == "milk" and sample.trial_labels
    np.testing.assert_allclose(sample.frame.depth_m, depth_frame())
    # Lifted: the two on-block rectangles (0 and 2); missed: the one beside the block (3). Corners to 3 decimals.
    assert len(sample.positives) == 2
    for read, index in zip((*sample.positives, *sample.negatives), (0, 2, 3), strict=True):
        np.testing.assert_allclose(_sorted(read.corners()), _sorted(RECTANGLES[index]["corners"]), atol=2e-3)
    assert len(sample.negatives) == 1
    trials = json.loads((tmp_path / "pcd2000.json").read_text())["trials"]
    assert [(t["rank"], t["cause"]) for t in trials] == [(0, "success"), (2, "success"), (3, "miss")]
    # The training job reads it beside other folders.
    assert [s.sample_id for s in load_samples([tmp_path])] == ["pcd2000", "pcd2001"]


def test_a_folder_resumes_where_it_stopped(tmp_path: Path) -> None:
    collect(BlockScene(), service(), [2000], tmp_path, tries=2, provenance={})
    again = BlockScene(kind="box")
    counts = collect(again, service(), [2000, 2001], tmp_path, tries=2, provenance={})
    assert set(again.resets) == {2001}  # seed 2000 was done
    assert counts["frames"] == 2
    assert (tmp_path / "objects.csv").read_text().splitlines() == ["sample,object", "pcd2000,milk", "pcd2001,box-2001"]
    third = BlockScene()
    assert collect(third, service(), [2000, 2001], tmp_path, tries=2, provenance={}) == counts
    assert third.resets == []  # nothing left to do; the folder's counts come back


def test_a_frame_the_service_finds_nothing_in_is_skipped(tmp_path: Path) -> None:
    def handler(request: httpx.Request) -> httpx.Response:
        return httpx.Response(422, json={"detail": "no object", "code": "no_object_found"})

    http = httpx.Client(transport=httpx.MockTransport(handler))
    client = GraspClient("http://grasp.test", http=http, retry=RetryPolicy(attempts=1), sleep=lambda _: None)
    scene = BlockScene()
    counts = collect(scene, client, [2000], tmp_path, tries=2, provenance={})
    assert counts == {} and scene.executed == [] and not list(tmp_path.glob("pcd*"))


def test_spread_tries_the_best_and_a_seeded_draw_from_the_rest() -> None:
    grasps = [Grasp.from_json(rectangle(5.0 + 6.0 * i, 24.0, 0.0, 0.9 - 0.01 * i)) for i in range(10)]
    picked = spread(grasps, tries=4, seed=2000)
    assert picked[0] == 0 and len(picked) == 4 and picked == sorted(set(picked))
    assert spread(grasps, tries=4, seed=2000) == picked  # deterministic by seed
    assert any(spread(grasps, tries=4, seed=s) != picked for s in range(2001, 2011))  # and varies with it
    assert spread([Grasp.from_json(r) for r in RECTANGLES], tries=5, seed=2000) == [0, 2, 3]  # fewer than tries


@dataclass
class TableScene(BlockScene):
    """The block scene as a cluttered table: three objects' specs, the first returned by ``reset``."""

    def reset(self, seed: int) -> Spec:
        self.resets.append(seed)
        return self.object_specs[0]

    @property
    def object_specs(self) -> tuple[Spec, ...]:
        return (Spec("milk"), Spec("box", [0.02, 0.02, 0.02]), Spec("lemon"))


def test_a_cluttered_table_is_asked_about_all_its_objects_and_recorded_as_a_table(tmp_path: Path) -> None:
    asked: list[bytes] = []

    def handler(request: httpx.Request) -> httpx.Response:
        asked.append(request.content)
        return httpx.Response(200, json=answer())

    http = httpx.Client(transport=httpx.MockTransport(handler))
    client = GraspClient("http://grasp.test", http=http, retry=RetryPolicy(attempts=1), sleep=lambda _: None)
    scene = TableScene()
    counts = collect(scene, client, [2000], tmp_path, tries=3, provenance={}, pick="spread", objects_per_scene=3)
    assert b'name="max_objects"\r\n\r\n3' in asked[0] and counts["by_kind"] == {
        "table": {"frames": 1, "tried": 3, "lifted": 2}
    }
    record = json.loads((tmp_path / "pcd2000.json").read_text())
    assert record["object"] == "table-2000"
    assert record["spec"] == {"kind": "table", "objects": [s.to_json() for s in scene.object_specs]}
    assert scene.resets == [2000] * 4  # the table reset before the capture and before each try
    # One object a seed: the request as it always was, no max_objects.
    asked.clear()
    collect(BlockScene(), client, [2001], tmp_path / "one", tries=1, provenance={})
    assert b'name="max_objects"' not in asked[0] and b'name="separate_touching"' not in asked[0]
    # Asked to split touching objects, every request says so.
    asked.clear()
    collect(TableScene(), client, [2002], tmp_path / "split", tries=1, provenance={}, pick="spread",
            objects_per_scene=3, separate_touching=True)  # fmt: skip
    assert asked and b'name="separate_touching"\r\n\r\ntrue' in asked[0]


def test_a_cluttered_tables_tries_are_execution_trials_only(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from clients.baxter_sim.collect import main

    with pytest.raises(SystemExit) as refused:
        main(["--objects-per-scene", "3", "--out", str(tmp_path)])  # --pick best: the forest's data
    assert refused.value.code == 2 and "--objects-per-scene needs --pick spread" in capsys.readouterr().err
