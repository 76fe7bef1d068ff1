"""The judgement of one grasp on a table of several objects (:func:`clients.baxter_sim.grasping.execute`) on a fake
scene: which object was lifted, and a neighbour pushed or knocked over on the way down counted as a collision. No
simulator: a grip site that follows its target, objects that rise with a closed gripper above them, and a
disturbance that moves a neighbour once the fingers are low (``test_grasping.py`` has the one-object fake)."""

from __future__ import annotations

from collections.abc import Callable
from types import SimpleNamespace

import numpy as np
import pytest

from clients.baxter_sim import grasping
from clients.baxter_sim.grasping import PUSH_TOLERANCE_M, Outcome, execute

#: Three objects' seen tops (world metres), a few centimetres apart; none on the table's midline.
TOPS = np.array([[0.02, 0.06, 0.82], [0.02, 0.11, 0.84], [0.08, 0.08, 0.83]])


class FakeEnv:
    def __init__(self, scene: ClutterScene) -> None:
        self.scene = scene
        self.timestep = 0

    def check_contact(self, gripper, geoms) -> bool:
        return False

    def _check_grasp(self, gripper, object_geoms) -> bool:
        return self.scene.holding is not None and self.scene.objects[self.scene.holding] == object_geoms


class ClutterScene:
    """Both grip sites go straight to their targets. A gripper that closes within 2 cm (x, y) of an object and
    less than 3 cm above its top holds it, and it rises with the gripper. ``disturb(scene)`` runs at every step
    while the open fingers are within 3 cm above the table's objects (the way down)."""

    def __init__(self, disturb: Callable[[ClutterScene], None] | None = None) -> None:
        rest = {"right": np.array([0.0, -0.5, 1.1]), "left": np.array([0.0, 0.5, 1.1])}
        self.sites = {arm: p.copy() for arm, p in rest.items()}
        self.targets = {arm: (p.copy(), np.eye(3)) for arm, p in rest.items()}
        self.gripper_action = {"right": -1.0, "left": -1.0}
        self.gripper_models = {"right": "right gripper", "left": "left gripper"}
        self.objects = [f"object{k}" for k in range(len(TOPS))]
        self.object = self.objects[0]
        self.world = TOPS.copy()
        self.up = np.tile([0.0, 0.0, 1.0], (len(TOPS), 1))
        self.holding: int | None = None
        self.grip_z: float | None = None
        self.disturb = disturb
        self.env = FakeEnv(self)

    def base_to_world(self) -> np.ndarray:
        return np.eye(4)

    def top_near(self, xy_world, radius_m: float) -> float | None:
        near = np.linalg.norm(self.world[:, :2] - np.asarray(xy_world)[:2], axis=1) < radius_m
        return float(self.world[near, 2].max()) if near.any() else None

    def eef_pose(self, arm: str) -> tuple[np.ndarray, np.ndarray]:
        return self.sites[arm].copy(), np.eye(3)

    def object_position(self) -> np.ndarray:
        return self.world[0].copy()

    def object_positions(self) -> np.ndarray:
        return self.world.copy()

    def object_up_axes(self) -> np.ndarray:
        return self.up.copy()

    def step(self) -> None:
        self.env.timestep += 1
        for arm, (target, _) in self.targets.items():
            self.sites[arm] = target.copy()
            site = self.sites[arm]
            if self.gripper_action[arm] < 0 and site[2] < TOPS[:, 2].max() + 0.03 and self.disturb is not None:
                self.disturb(self)
            distances = np.linalg.norm(self.world[:, :2] - site[:2], axis=1)
            nearest = int(np.argmin(distances))
            closes = self.gripper_action[arm] > 0 and self.holding is None
            if closes and distances[nearest] < 0.02 and site[2] < self.world[nearest, 2] + 0.03:
                self.holding, self.grip_z = nearest, float(site[2])
            if self.holding is not None and self.grip_z is not None:
                self.world[self.holding, 2] = TOPS[self.holding, 2] + max(0.0, site[2] - self.grip_z)

    def hold(self, steps: int) -> None:
        for _ in range(steps):
            self.step()


def at(k: int, offset=(0.0, 0.0)) -> SimpleNamespace:
    """A pose on object ``k``'s top (shifted by ``offset``, metres), closing along world x."""
    position = TOPS[k] + np.array([*offset, 0.0])
    return SimpleNamespace(position_m=position, closing_axis=np.array([1.0, 0.0, 0.0]))


def push(k: int, metres: float) -> Callable[[ClutterScene], None]:
    def disturb(scene: ClutterScene) -> None:
        scene.world[k, 0] = TOPS[k, 0] + metres

    return disturb


def tip(k: int, degrees: float) -> Callable[[ClutterScene], None]:
    def disturb(scene: ClutterScene) -> None:
        scene.up[k] = [np.sin(np.radians(degrees)), 0.0, np.cos(np.radians(degrees))]

    return disturb


@pytest.mark.parametrize(
    ("pose", "disturb", "cause", "aimed", "lifted", "detail"),
    [
        (at(1), None, "success", 1, (1,), "lifted"),
        (at(2), None, "success", 2, (2,), "lifted"),
        # The aimed object is the nearest to the grasp centre, even off its middle.
        (at(0, (0.012, 0.0)), None, "success", 0, (0,), "lifted"),
        (at(1), push(0, PUSH_TOLERANCE_M + 0.01), "collision", 1, (), "the fingers pushed neighbour 0 3.0 cm"),
        (at(1), push(0, PUSH_TOLERANCE_M - 0.01), "success", 1, (1,), "lifted"),
        (at(1), tip(2, 60.0), "collision", 1, (), "the fingers knocked neighbour 2 over (tilted 60°)"),
        (at(1), tip(2, 10.0), "success", 1, (1,), "lifted"),
        # The aimed object itself pushed: the collision it always was.
        (at(1), push(1, 0.03), "collision", 1, (), "the fingers pushed the object 3.0 cm"),
        # Closed beside everything: nothing between the fingers.
        (at(2, (0.0, -0.04)), None, "miss", 2, (), "closed without"),
    ],
    ids=[
        "lifts-1",
        "lifts-2",
        "aimed-is-nearest",
        "neighbour-pushed",
        "neighbour-nudged",
        "neighbour-knocked-over",
        "neighbour-tilted-a-little",
        "aimed-pushed",
        "closed-on-nothing",
    ],
)
def test_the_judgement_names_the_object(monkeypatch, pose, disturb, cause, aimed, lifted, detail) -> None:
    monkeypatch.setattr(grasping, "between_fingers", lambda env, gripper, obj: env._check_grasp(gripper, obj))
    scene = ClutterScene(disturb)
    outcome = execute(scene, pose, 0.05)
    assert outcome.cause == cause, outcome.detail
    assert (outcome.aimed, outcome.lifted) == (aimed, lifted)
    assert outcome.judged == (lifted[0] if lifted else aimed)
    assert detail in outcome.detail
    if lifted:
        assert outcome.lift_m >= grasping.MIN_LIFT_M
        assert outcome.to_json()["lifted"] == list(lifted)


def test_a_one_object_outcome_keeps_its_record() -> None:
    """The clutter fields are no part of a lone object's record (the single-object summary stays as it was)."""
    keys = set(Outcome("success", arm="left", lift_m=0.15).to_json())
    assert keys == {
        "cause",
        "arm",
        "lift_m",
        "grasped_after_close",
        "between_fingers",
        "held_by_pads",
        "detail",
        "target_world",
        "steps",
    }
    several = Outcome("success", aimed=1, lifted=(1,), judged=1).to_json()
    assert (several["aimed"], several["lifted"], several["judged"]) == (1, [1], 1)
