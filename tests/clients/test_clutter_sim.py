"""Cluttered tables in the simulator, run in its own venv (``.venv-sim``) through a subprocess: a seeded table of
three objects (placed beside each other, in reach, the same for the same seed; one put aside and the arms parked
out of view), the lone object of a few seeds exactly where it was before tables of several existed, and one table
cleared against the service on its default model (``clients.robot_client --objects-per-scene 2``, ~40 s). Skipped,
with the reason, where the sim venv is missing or cannot render."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

#: The outcome causes (clients/baxter_sim/grasping.py, which imports robosuite's scene: not importable here).
CAUSES = {"success", "no_detection", "unreachable", "collision", "slip", "miss"}
REPO = Path(__file__).resolve().parents[2]
SIM_PYTHON = REPO / ".venv-sim" / "bin" / "python"

#: A lone object per seed as the scene placed it before ``objects_per_scene`` (kind, settled world position in
#: metres), measured with the code of commit 95bb5ed: a table of one must keep them.
LONE_OBJECTS = {
    1000: ("cylinder", [0.044439165021211674, 0.07979295058720115, 0.8323308841159329]),
    1003: ("can", [-0.041626128217345584, 0.007037168253665361, 0.8400712949599556]),
    1007: ("box", [-0.0062203740350645345, 0.026850840722472142, 0.8246766287964633]),
}

ROBOT_PIXELS = """
def robot_pixels(scene):
    seg, model = scene.segmentation(), scene.env.sim.model
    bodies = [b for b in range(model.nbody) if (model.body_id2name(b) or "").startswith(("robot0_", "gripper0_"))]
    return int(sum((seg == b).sum() for b in bodies))
"""

TABLE_FACTS = (
    ROBOT_PIXELS
    + """
import json
from clients.baxter_sim.scene import BaxterScene, OBJECT_X_RANGE, OBJECT_Y_RANGE
facts = []
with BaxterScene(1003, objects_per_scene=3) as scene:
    for seed in (1003, 1003, 1010):
        scene.reset(seed)
        facts.append({
            "kinds": [s.kind for s in scene.object_specs],
            "positions": scene.object_positions().tolist(),
            "gaps_m": scene.neighbour_gaps_m(),
            "on_table": scene.on_table(),
            "robot_pixels": robot_pixels(scene),
            "ranges": [OBJECT_X_RANGE, OBJECT_Y_RANGE],
        })
    scene.put_aside([1])
    scene.park()
    facts.append({"on_table": scene.on_table(), "robot_pixels": robot_pixels(scene)})
print(json.dumps(facts))
"""
)

LONE_FACTS = """
import json
from clients.baxter_sim.scene import BaxterScene
facts = {}
with BaxterScene(1000) as scene:
    for seed in (1000, 1003, 1007):
        spec = scene.reset(seed)
        facts[seed] = [spec.kind, scene.object_position().tolist(), [s.kind for s in scene.object_specs]]
print(json.dumps(facts))
"""


def _in_sim_venv(*args: str, timeout_s: float = 120) -> subprocess.CompletedProcess:
    """``python args…`` in the sim's venv; skips (with the reason) where there is none or it cannot render."""
    if not (REPO / ".venv-sim" / ".installed").exists():
        pytest.skip(f"no sim venv at {SIM_PYTHON.parent.parent} (make .venv-sim/.installed builds it; it needs PyPI)")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["MUJOCO_GL"] = "egl"
    command = [str(SIM_PYTHON), *args]
    done = subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout_s, check=False)
    if done.returncode != 0 and "EGL" in done.stderr:
        pytest.skip(f"the sim venv cannot render headless here: {done.stderr.strip().splitlines()[-1]}")
    assert done.returncode == 0, done.stderr[-3000:]
    return done


def _last_json(done: subprocess.CompletedProcess):
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def tables() -> list[dict]:
    return _last_json(_in_sim_venv("-c", TABLE_FACTS))


def test_a_table_of_three_in_reach_with_touching_neighbours(tables: list[dict]) -> None:
    for table in tables[:3]:
        assert len(table["kinds"]) == 3 and table["on_table"] == [0, 1, 2]
        (x_low, x_high), (y_low, y_high) = table["ranges"]
        # Placed in the reachable range; the drop to the table may move an object a few millimetres.
        assert all(
            x_low - 0.005 <= x <= x_high + 0.005 and y_low - 0.005 <= y <= y_high + 0.005
            for x, y, _ in table["positions"]
        )
        # Every object stands beside another: a few millimetres apart or touching, and none inside another.
        assert all(-0.002 <= gap <= 0.008 for gap in table["gaps_m"]), table["gaps_m"]
        assert table["robot_pixels"] == 0


def test_the_same_seed_makes_the_same_table(tables: list[dict]) -> None:
    first, again, other = tables[:3]
    assert (first["kinds"], first["positions"]) == (again["kinds"], again["positions"])
    assert first["positions"] != other["positions"]


def test_an_object_put_aside_leaves_the_table_and_the_arms_park_out_of_view(tables: list[dict]) -> None:
    assert tables[3] == {"on_table": [0, 2], "robot_pixels": 0}


def test_a_lone_object_is_where_it_always_was() -> None:
    facts = _last_json(_in_sim_venv("-c", LONE_FACTS))
    for seed, (kind, position) in LONE_OBJECTS.items():
        got_kind, got_position, kinds = facts[str(seed)]
        assert (got_kind, kinds) == (kind, [kind])
        assert got_position == pytest.approx(position, abs=1e-6)


def test_one_table_cleared_against_the_service(tmp_path: Path) -> None:
    if not (REPO / ".venv" / "bin" / "uvicorn").exists():
        pytest.skip("--spawn-service needs the service's venv (.venv)")
    _in_sim_venv(
        "-m", "clients.robot_client", "--spawn-service", "--objects-per-scene", "2", "--episodes", "1",
        "--seed", "1001", "--out", str(tmp_path), timeout_s=300,
    )  # fmt: skip
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary_clutter.json", "table_1001.png"]
    summary = json.loads((tmp_path / "summary_clutter.json").read_text())
    assert (summary["objects_per_scene"], summary["max_objects"], summary["selection"]) == (2, 2, "service")
    assert summary["tables"] == 1 and 1 <= summary["attempts"] <= 4
    (table,) = summary["per_table"]
    assert table["seed"] == 1001 and len(table["kinds"]) == 2
    assert sorted(table["removed"] + table["left"] + table["fell"]) == [0, 1]
    for attempt in table["attempts"]:
        assert attempt["cause"] in CAUSES
        assert attempt["object"] in ({None} if attempt["cause"] == "no_detection" else {0, 1})
    assert summary["successes"] == sum(a["cause"] == "success" for a in table["attempts"])
    assert summary["grasp_latency_ms_p50"] is not None


#: A table of three, its state saved with a grasp at its first object's centre ready (``scene``, ``pose``,
#: ``saved``, ``facts``); a script goes on from it, indented into the scene's ``with``.
SAVED_TABLE = """
import json, sys
from types import SimpleNamespace
import numpy as np
sys.path.insert(0, "studies")
from paired_states import SavedState
from clients.baxter_sim.scene import BaxterScene
facts = []
with BaxterScene(1000, objects_per_scene=3) as scene:
    scene.capture()
    world_to_base = np.linalg.inv(scene.base_to_world())
    position = (world_to_base @ np.append(scene.object_positions()[0], 1.0))[:3]
    pose = SimpleNamespace(position_m=position, closing_axis=world_to_base[:3, :3] @ np.array([1.0, 0.0, 0.0]))
    saved = SavedState.of(scene)
"""

RESTORE_FACTS = (
    SAVED_TABLE
    + """
    for _ in range(2):
        outcome = scene.execute(pose, 0.05)
        facts.append([outcome.cause, outcome.lift_m, np.asarray(scene.env.sim.data.qpos).tolist(), scene.on_table()])
        saved.restore(scene)
print(json.dumps(facts))
"""
)


def test_a_saved_table_state_restored_runs_the_same_grasp_again_exactly() -> None:
    """``studies/paired_states.py`` compares two grasps on one table state: a grasp executed, the state restored,
    and the grasp executed again, ends exactly as the first time (the simulator is deterministic from it)."""
    first, again = _last_json(_in_sim_venv("-c", RESTORE_FACTS))
    assert first[0] == "success" and first[1] > 0.1
    assert again == first


SWITCHED_RESTORE_FACTS = (
    SAVED_TABLE
    + """
    for ranges in (scene.finger_ranges, "robosuite", scene.finger_ranges):
        scene.fingers_use(ranges)
        outcome = scene.execute(pose, 0.05)
        facts.append([ranges, outcome.cause, outcome.lift_m, np.asarray(scene.env.sim.data.qpos).tolist()])
        saved.restore(scene)
        scene.fingers_use(scene.finger_ranges)
print(json.dumps(facts))
"""
)


def test_a_grasp_with_other_finger_ranges_leaves_nothing_behind_the_restore() -> None:
    """``studies/paired_states.py --b-finger-ranges``: arm B's grasp executed with the other ranges, the state
    restored and the scene's own ranges back, and the grasp then ends exactly as it did before that detour; the
    detour itself is another grasp (the fingers open to another span)."""
    own, other, again = _last_json(_in_sim_venv("-c", SWITCHED_RESTORE_FACTS))
    assert own[0] == "joints" and other[0] == "robosuite"
    assert own[1] == "success" and again == own
    assert other[3] != own[3]


STATE_CANDIDATES_REPORT = """
import json, sys
sys.path.insert(0, "studies")
from state_candidates import report
answer = lambda rank, cause: {"rank": rank, "cause": cause}
tables = [{"seed": 1, "states": [
    {"loop": "success", "answers": [answer(1, "success"), answer(2, "slip")]},
    {"loop": "slip", "answers": [answer(1, "slip"), answer(2, "slip"), answer(3, "success")]},
    {"loop": "no_detection", "answers": []},
]}]
print(json.dumps(report(tables)))
"""


def test_the_state_candidates_report_counts_what_later_answers_rescue() -> None:
    """``studies/state_candidates.py --report``: a state the loop failed, where the third answer lifted, is rescued;
    one with no answer is counted as failed but cannot be."""
    lines = _last_json(_in_sim_venv("-c", STATE_CANDIDATES_REPORT))
    assert lines[0] == "3 states on 1 tables; the loop lifted 1"
    assert lines[1] == "answers 1..1: some lifted in 1/3 states; answer 1 lifted 1/2"
    assert lines[3] == "answers 1..3: some lifted in 2/3 states; answer 3 lifted 1/1"
    assert lines[4] == "where answer 1 lifted, later answers lifted 0/1"
    assert lines[5] == "where answer 1 failed, later answers lifted 1/2"
    assert lines[6] == "of the 2 states the loop failed (1 with an answer), a later answer lifted in 1"
