"""The execution's control flow (:func:`clients.baxter_sim.grasping.execute`) on a fake scene: no simulator, a
grip site that follows its target except where an arm is told it cannot reach, and an object that rises with a
closed gripper above it. What the real simulator does is tested in ``test_baxter_sim.py`` (sim venv)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from clients.baxter_sim import grasping
from clients.baxter_sim.grasping import (
    GRASP_DEPTH_M,
    LIFT_M,
    PRE_GRASP_M,
    TIP_BEYOND_SITE_M,
    TIP_CLEARANCE_M,
    execute,
)
from clients.baxter_sim.scene import TABLE_TOP_Z

OBJECT_WORLD = np.array([0.02, 0.004, 0.82])  # its seen top; near the table's midline: the left arm goes first
#: Where the grip site goes above it (the fingertips GRASP_DEPTH_M below the top, clear of the table), and the
#: pre-grasp above that.
GRIP_SITE_Z = max(OBJECT_WORLD[2] - GRASP_DEPTH_M, TABLE_TOP_Z + TIP_CLEARANCE_M) + TIP_BEYOND_SITE_M
PRE_GRASP_Z = GRIP_SITE_Z + PRE_GRASP_M


class FakeEnv:
    """The few robosuite calls the execution makes: contacts are read from the fake scene's state."""

    def __init__(self, scene: FakeScene) -> None:
        self.scene = scene
        self.timestep = 0

    def check_contact(self, gripper, geoms) -> bool:
        return False

    def _check_grasp(self, gripper, object_geoms) -> bool:
        return self.scene.holding is not None


class FakeScene:
    """Each arm's grip site moves straight to its target, clamped to ``reach_z[arm]`` from above: an arm with a
    floor higher than the pre-grasp stalls there. A closed gripper within 3 cm of the object holds it."""

    def __init__(self, reach_z: dict[str, float], lag_m: np.ndarray | None = None) -> None:
        self.reach_z = reach_z
        #: How far (world metres) each grip site settles short of its target: a controller's steady error.
        self.lag_m = np.zeros(3) if lag_m is None else np.asarray(lag_m, dtype=float)
        rest = {"right": np.array([0.0, -0.5, 1.1]), "left": np.array([0.0, 0.5, 1.1])}
        self.sites = {arm: position.copy() for arm, position in rest.items()}
        self.targets = {arm: (position.copy(), np.eye(3)) for arm, position in rest.items()}
        self.gripper_action = {"right": -1.0, "left": -1.0}
        self.gripper_models = {"right": "right gripper", "left": "left gripper"}
        self.object = "object"
        self.object_world = OBJECT_WORLD.copy()
        self.holding: str | None = None
        self.rest = {arm: position.copy() for arm, position in rest.items()}
        self.visits: list[tuple[str, np.ndarray]] = []  # (arm, grip site) per arm per step, in order
        self.env = FakeEnv(self)

    def base_to_world(self) -> np.ndarray:
        return np.eye(4)

    def top_near(self, xy_world, radius_m: float) -> float | None:
        return float(OBJECT_WORLD[2])

    def eef_pose(self, arm: str) -> tuple[np.ndarray, np.ndarray]:
        return self.sites[arm].copy(), np.eye(3)

    def object_position(self) -> np.ndarray:
        return self.object_world.copy()

    def step(self) -> None:
        self.env.timestep += 1
        for arm, (target, _) in self.targets.items():
            site = target - self.lag_m
            self.sites[arm] = np.array([site[0], site[1], max(site[2], self.reach_z[arm])])
            self.visits.append((arm, self.sites[arm].copy()))
            near = np.linalg.norm(self.sites[arm][:2] - self.object_world[:2]) < 0.03
            if self.gripper_action[arm] > 0 and near and self.sites[arm][2] < OBJECT_WORLD[2] + 0.05:
                self.holding = arm
            if self.holding == arm:
                self.object_world[2] = OBJECT_WORLD[2] + max(0.0, self.sites[arm][2] - self.lowest(arm))

    def lowest(self, arm: str) -> float:
        return min(site[2] for a, site in self.visits if a == arm)

    def hold(self, steps: int) -> None:
        for _ in range(steps):
            self.step()


def pose() -> SimpleNamespace:
    return SimpleNamespace(position_m=OBJECT_WORLD.copy(), closing_axis=np.array([1.0, 0.0, 0.0]))


def patched(monkeypatch) -> None:
    """The judgement reads the fake scene's holder instead of robosuite's contact groups."""
    monkeypatch.setattr(grasping, "between_fingers", lambda env, gripper, obj: env.scene.holding is not None)


def test_the_nearer_arm_grasps_when_it_reaches(monkeypatch) -> None:
    patched(monkeypatch)
    scene = FakeScene({"right": 0.0, "left": 0.0})
    outcome = execute(scene, pose(), 0.05)
    assert outcome.cause == "success", outcome.detail
    assert outcome.arm == "left"
    assert outcome.lift_m > 0.1
    assert "pre-grasp" not in outcome.detail
    assert all(np.allclose(site, scene.rest["right"]) for arm, site in scene.visits if arm == "right")  # never moved


def test_the_other_arm_tries_when_the_first_stalls_short_of_the_pre_grasp(monkeypatch) -> None:
    patched(monkeypatch)
    scene = FakeScene({"right": 0.0, "left": PRE_GRASP_Z + 0.05})  # the left arm stops 5 cm above its pre-grasp
    outcome = execute(scene, pose(), 0.05)
    assert outcome.cause == "success", outcome.detail
    assert outcome.arm == "right"
    assert outcome.detail.startswith("the left arm's pre-grasp missed by 5.0 cm; the right arm: lifted")
    # The left arm went to its stall, then was sent back to where it was parked before the right arm moved.
    steps = list(zip(scene.visits[0::2], scene.visits[1::2], strict=True))  # (right, left) per step
    first_right_move = next(k for k, (right, _) in enumerate(steps) if not np.allclose(right[1], scene.rest["right"]))
    assert any(np.linalg.norm(left[1][:2] - OBJECT_WORLD[:2]) < 1e-6 for _, left in steps[:first_right_move])
    assert np.allclose(steps[first_right_move - 1][1][1], scene.rest["left"])  # and was back at its park
    assert scene.holding == "right"
    assert outcome.lift_m >= LIFT_M - 0.02


def test_unreachable_when_neither_arm_reaches(monkeypatch) -> None:
    patched(monkeypatch)
    high = PRE_GRASP_Z + 0.04
    outcome = execute(FakeScene({"right": high, "left": high}), pose(), 0.05)
    assert outcome.cause == "unreachable"
    assert outcome.detail == "the left arm's pre-grasp missed by 4.0 cm; the right arm's pre-grasp missed by 4.0 cm"
    assert outcome.arm == "left"


#: A steady error past the reach tolerance (2 cm): the grip site settles 2 cm short in x and 1.5 cm in z.
LAG_M = np.array([0.02, 0.0, 0.015])


def test_a_steady_error_past_the_tolerance_leaves_both_arms_short_of_the_pre_grasp(monkeypatch) -> None:
    patched(monkeypatch)
    outcome = execute(FakeScene({"right": 0.0, "left": 0.0}, lag_m=LAG_M), pose(), 0.05)
    assert outcome.cause == "unreachable"
    assert outcome.detail == "the left arm's pre-grasp missed by 2.5 cm; the right arm's pre-grasp missed by 2.5 cm"


def test_a_corrected_tracking_feeds_the_error_back_and_reaches(monkeypatch) -> None:
    """``arm_tracking`` "corrected": the pre-grasp's settle moves the command by the whole error, the descent's
    sideways only (so the grasp ends the z lag short of its depth, less than the tolerance), the lift carries the
    offset, and the move back to the park drops it."""
    patched(monkeypatch)
    scene = FakeScene({"right": 0.0, "left": 0.0}, lag_m=LAG_M)
    scene.arm_tracking = "corrected"
    scene.tracking_offsets = {"right": np.zeros(3), "left": np.zeros(3)}
    outcome = execute(scene, pose(), 0.05)
    assert outcome.cause == "success", outcome.detail
    assert outcome.arm == "left"
    # The descent kept the pre-grasp's z offset and corrected x: the grasp's own error is what is left of the lag.
    assert outcome.reach_error_m < grasping.REACH_TOLERANCE_M / 4
    assert np.allclose(scene.tracking_offsets["left"], LAG_M)
    assert np.allclose(scene.tracking_offsets["right"], 0.0)  # the right arm never moved
    grasping._move(scene, "left", scene.rest["left"], np.eye(3), steps=5, settle=0)  # back to the park
    assert np.allclose(scene.tracking_offsets["left"], 0.0)
    assert np.allclose(scene.sites["left"], scene.rest["left"] - LAG_M)


def test_the_osc_tracking_ignores_the_correction_asked_for(monkeypatch) -> None:
    scene = FakeScene({"right": 0.0, "left": 0.0}, lag_m=LAG_M)
    target = np.array([0.05, 0.3, 1.0])
    error = grasping._move(scene, "left", target, np.eye(3), steps=5, settle=40, correct="full")
    assert error == pytest.approx(np.linalg.norm(LAG_M))
    assert np.allclose(scene.targets["left"][0], target)
