"""Executing one grasp on the simulated Baxter, and judging it from the simulator's state.

**The approach is top-down, along the table's normal**, whatever the service's pose says about its approach. The
service's default approach is the camera's optical axis (~24° off vertical on this head camera) and its ``normal``
option the surface normal of the grasped strip; both are directions seen by the camera, not the robot's best way
in. Coming straight down keeps both fingers' tips at one height above the table (a tilted approach puts one
fingertip into the table first on a low object), needs the smallest wrist motion from Baxter's parked pose, and is
the approach the Cornell-style rectangle assumes (a parallel grasp seen from above). From the service's pose the
robot takes the **position** (x, y of the grasp centre) and the **closing axis** projected onto the table plane.

**The grasp height is chosen here, not taken from the pose**: the pose is a point on the visible top surface, so
descending to it would close the fingertips on the top's edge. The fingertips go :data:`GRASP_DEPTH_M` below the
top, but never lower than :data:`TIP_CLEARANCE_M` above the table (robosuite's pads sit at the fingers' ends, and
the fingertips are :data:`TIP_BEYOND_SITE_M` beyond the grip site the controller tracks).

**Success** is the issue's "lifted and still between the fingers after the hold": the object rose at least
:data:`MIN_LIFT_M` and touches both fingers (any of each finger's geoms: its body, tip or pad; :func:`between_fingers`).
Until 2026-12-16 it was robosuite's own ``_check_grasp``, which wants both *pads* in contact: it called milk
cartons carried well past the lift, wedged between the fingers above the pads, slips (``reports/sim/earlier/``).
Both judgements are recorded in every outcome (``between_fingers``, ``held_by_pads``); the reports say which seeds
were run with which.

**On a table of several objects** (a scene whose ``objects`` hold more than one) the same judgement is made of each:
the object lifted is the one between the fingers that rose at least :data:`MIN_LIFT_M` (``Outcome.lifted``, with
``Outcome.judged`` the one judged: lifted, else held after the close, else the one aimed at, the nearest to the
grasp centre). On the way down, a neighbour (any object but the one aimed at) pushed more than
:data:`PUSH_TOLERANCE_M` or knocked over (tilted past :data:`KNOCKED_OVER_DEG`) is a collision, as the aimed
object pushed is. A scene of one object is judged exactly as before (the same steps, reads and decisions).

The opening: the gripper opens fully (robosuite's Rethink gripper is driven open / closed, not to a width), or,
given ``preshape_m``, its target is set to that width (:meth:`~clients.baxter_sim.scene.BaxterScene.preshape`); the
service's ``opening_m`` is recorded and refused only when it exceeds what the gripper spans.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from clients.baxter_sim.scene import TABLE_TOP_Z, nearest_symmetric

CAUSES = ("success", "no_detection", "unreachable", "collision", "slip", "miss")
#: How far (metres) below the seen top the fingertips go. 2.5 cm rather than 3.5: on the low, rounded loaf of bread
#: (4.7 cm) 3.5 cm put the pads on its bulging lower half, which squeezed it out upwards (tuning seeds 1000–1039
#: with the robot's selection: 36/40 lifted at 2.5 cm, 33/40 at 3.5 cm; bread 3/4 against 1/4).
GRASP_DEPTH_M = 0.025
TIP_CLEARANCE_M = 0.012
TIP_BEYOND_SITE_M = 0.01
#: The neighbourhood (metres around the grasp centre) whose highest point sets the grasp height.
TOP_RADIUS_M = 0.02
PRE_GRASP_M = 0.12
CLOSE_STEPS = 15
LIFT_STEPS = 30
LIFT_M = 0.15
#: A success lifts the object at least this far (metres) and it is still between the fingers after the hold.
MIN_LIFT_M = 0.10
#: The tracking error (metres) past which a waypoint counts as not reached.
REACH_TOLERANCE_M = 0.02
#: How far (metres) the object may be pushed before the fingers close without it counting as a collision.
PUSH_TOLERANCE_M = 0.02
#: A neighbour whose up axis tilts more than this (degrees) on the way down was knocked over: a collision.
KNOCKED_OVER_DEG = 30.0
MAX_OPENING_M = 0.079
OTHER_ARM = {"right": "left", "left": "right"}
#: The scene's ``arm_tracking`` ``"corrected"`` (:data:`clients.baxter_sim.scene.ARM_TRACKINGS`): every this many
#: steps of a move's settle, the commanded target is moved by the grip site's remaining error (an outer, integral
#: loop around robosuite's OSC, which has none and settles short of targets across the table:
#: ``reports/studies/arm_tracking/``).
CORRECT_EVERY_STEPS = 15
#: A corrected move settles for at least this many steps (it stops early once within a quarter of the tolerance).
CORRECTED_SETTLE_STEPS = 75
#: The correction's bound (metres, each axis of the command's offset from the target).
MAX_CORRECTION_M = 0.10


@dataclass
class Outcome:
    """What one executed grasp did. ``cause`` is one of :data:`CAUSES`; ``arm`` the arm that tried; ``lift_m``
    the object's rise (metres) after the hold; ``target_world`` the grip site's grasp position; ``detail`` says
    why, in words. On a table of several objects (``None`` with one): ``aimed`` the index (in the scene's
    ``objects``) of the one nearest the grasp centre, ``lifted`` those lifted and held, ``judged`` the one judged
    (lifted, else held after the close, else aimed at), whose rise ``lift_m`` is, and ``reach_error_m`` how far
    (metres) the grip site ended from its grasp position after the descent (``None`` before a descent)."""

    cause: str
    arm: str = ""
    lift_m: float = 0.0
    grasped_after_close: bool = False
    between_fingers: bool = False
    held_by_pads: bool = False
    detail: str = ""
    target_world: list[float] = field(default_factory=list)
    steps: int = 0
    aimed: int | None = None
    lifted: tuple[int, ...] | None = None
    judged: int | None = None
    reach_error_m: float | None = None

    @property
    def success(self) -> bool:
        return self.cause == "success"

    def to_json(self) -> dict[str, object]:
        # A one-object outcome keeps its record as it was; the clutter fields come only where they mean something.
        clutter = {}
        if self.lifted is not None:
            clutter = {"aimed": self.aimed, "lifted": list(self.lifted), "judged": self.judged}
            if self.reach_error_m is not None:
                clutter["reach_error_m"] = round(self.reach_error_m, 4)
        return {
            "cause": self.cause,
            "arm": self.arm,
            "lift_m": round(self.lift_m, 4),
            "grasped_after_close": self.grasped_after_close,
            "between_fingers": self.between_fingers,
            "held_by_pads": self.held_by_pads,
            "detail": self.detail,
            "target_world": [round(v, 4) for v in self.target_world],
            "steps": self.steps,
            **clutter,
        }


def between_fingers(env, gripper, object_model) -> bool:
    """Whether the object touches both fingers: a geom of each of the gripper's ``left_finger`` and
    ``right_finger`` groups (finger, fingertip, pad) in contact with one of the object's."""
    groups = [gripper.important_geoms["left_finger"], gripper.important_geoms["right_finger"]]
    return bool(env._check_grasp(gripper=groups, object_geoms=object_model))


@dataclass(frozen=True)
class _Before:
    """The scene's objects before a grasp: body origins (N, 3) world metres, up axes (N, 3) (``None`` with one
    object: nothing reads them), the one aimed at, and the object models (the scene's ``objects``)."""

    positions: NDArray[np.float64]
    up: NDArray[np.float64] | None
    aimed: int
    models: list

    @property
    def several(self) -> bool:
        return len(self.models) > 1


def _positions(scene, before: _Before) -> NDArray[np.float64]:
    """Every object's body origin now, (N, 3) world metres (a one-object scene's ``object_position()``)."""
    return scene.object_positions() if before.several else scene.object_position()[None]


def _before(scene, target_xy: NDArray[np.float64]) -> _Before:
    """The objects' state before the grasp whose grip site goes to ``target_xy`` (world metres)."""
    models = list(getattr(scene, "objects", None) or [scene.object])
    if len(models) == 1:
        return _Before(scene.object_position()[None], None, 0, models)
    positions = scene.object_positions()
    aimed = int(np.argmin(np.linalg.norm(positions[:, :2] - target_xy[:2], axis=1)))
    return _Before(positions, scene.object_up_axes(), aimed, models)


def _disturbed(scene, before: _Before) -> str | None:
    """Which neighbour (any object but the one aimed at) was pushed past :data:`PUSH_TOLERANCE_M` or knocked over
    since ``before``, in words; ``None`` when none was, or the scene has one object."""
    if not before.several:
        return None
    moved = np.linalg.norm((scene.object_positions() - before.positions)[:, :2], axis=1)
    cosines = np.clip(np.sum(scene.object_up_axes() * before.up, axis=1), -1.0, 1.0)
    tilts = np.degrees(np.arccos(cosines))
    for k in range(len(before.models)):
        if k == before.aimed:
            continue
        if tilts[k] > KNOCKED_OVER_DEG:
            return f"the fingers knocked neighbour {k} over (tilted {tilts[k]:.0f}°)"
        if moved[k] > PUSH_TOLERANCE_M:
            return f"the fingers pushed neighbour {k} {moved[k] * 100:.1f} cm"
    return None


def grasp_target(scene, position_base: NDArray[np.float64], closing_base: NDArray[np.float64], arm: str | None = None):
    """The arm to use, and its grip site's world position and rotation, for a top-down grasp at the service's pose
    (base frame). Unless ``arm`` is given, the arm on the object's side of the table's midline: Baxter's upper arm
    hits its torso reaching across, and the controller stalls short of the target."""
    base_to_world = scene.base_to_world()
    top = base_to_world[:3, :3] @ position_base + base_to_world[:3, 3]
    closing = base_to_world[:3, :3] @ closing_base
    # The pose's z is the median depth of the rectangle's middle strip, which on an edge or a tapering top (a
    # bottle's shoulder) lies below the highest point under the fingers' path: the robot's own frame says how high
    # the object stands around the grasp centre, and the fingertips go GRASP_DEPTH_M below the higher of the two.
    seen_top = scene.top_near(top[:2], radius_m=TOP_RADIUS_M)
    top_z = top[2] if seen_top is None else max(top[2], seen_top)
    tip_z = max(top_z - GRASP_DEPTH_M, TABLE_TOP_Z + TIP_CLEARANCE_M)
    position = np.array([top[0], top[1], tip_z + TIP_BEYOND_SITE_M])
    if arm is None:
        arm = "right" if position[1] < 0 else "left"
    _, current = scene.eef_pose(arm)
    return arm, position, nearest_symmetric(closing[:2], current)


def _move(scene, arm, position, rotation, steps: int, settle: int, watch=None, correct: str = "none") -> float:
    """Interpolate the ``arm``'s target to ``position`` over ``steps`` control steps, then hold up to ``settle``
    more until within tolerance; calls ``watch()`` after each step; returns the final position error (metres).

    With the scene's ``arm_tracking`` ``"corrected"``, the command is the target plus the arm's offset
    (``scene.tracking_offsets``, carried from move to move), and ``correct`` says how the settle updates it:
    ``"full"`` by the whole error (the pre-grasp, in free air), ``"lateral"`` by its horizontal part only (the
    descent, where the fingers may land on something: pushing down harder would press into it), ``"carry"`` not at
    all (the lift and the rise after it, whose settles stay as short as they are), ``"none"`` not at all, the offset
    dropped (the moves back to the park, which need no precision). Otherwise (``"osc"``) the command is the target,
    and ``correct`` is ignored."""
    corrected = getattr(scene, "arm_tracking", "osc") == "corrected"
    offset = scene.tracking_offsets[arm] if corrected else np.zeros(3)
    start, _ = scene.eef_pose(arm)
    start_target = scene.targets[arm][0] - offset
    if corrected and correct == "none":
        offset = scene.tracking_offsets[arm] = np.zeros(3)
    origin = start_target if np.linalg.norm(start_target - start) < REACH_TOLERANCE_M else start
    for k in range(1, steps + 1):
        scene.targets[arm] = (origin + (position - origin) * (k / steps) + offset, rotation)
        scene.step()
        if watch is not None:
            watch()
    updating = corrected and correct in ("full", "lateral")
    if updating:
        settle = max(settle, CORRECTED_SETTLE_STEPS)
    for count in range(1, settle + 1):
        error = position - scene.eef_pose(arm)[0]
        if np.linalg.norm(error) < REACH_TOLERANCE_M / 4:
            break
        if updating and count % CORRECT_EVERY_STEPS == 0:
            step = error if correct == "full" else np.array([error[0], error[1], 0.0])
            offset = np.clip(offset + step, -MAX_CORRECTION_M, MAX_CORRECTION_M)
            scene.tracking_offsets[arm] = offset
            scene.targets[arm] = (position + offset, rotation)
        scene.step()
        if watch is not None:
            watch()
    return float(np.linalg.norm(scene.eef_pose(arm)[0] - position))


def execute(scene, pose_base, opening_m: float, preshape_m: float | None = None) -> Outcome:
    """Open, pre-grasp :data:`PRE_GRASP_M` above, descend, close, lift :data:`LIFT_M`, hold; judge from the sim.

    ``pose_base`` is the service's pose in the base frame (anything with ``position_m`` and ``closing_axis``).
    ``preshape_m``: on the way to the pre-grasp the fingers go to stand that far apart (``scene.preshape``), not
    fully open; ``None`` opens them fully.
    When the first arm (:func:`grasp_target`) stalls short of the pre-grasp, it goes back to where it was parked
    and the other arm tries: near the table's midline either may be the one that reaches, and the pre-grasp is in
    free air above the object, so nothing has been touched yet. The outcome's ``detail`` then names the first
    arm's miss.
    """
    if not np.isfinite(opening_m) or opening_m > MAX_OPENING_M + 1e-3:
        return Outcome("unreachable", detail=f"opening {opening_m:.3f} m is wider than the gripper's {MAX_OPENING_M}")
    position_base, closing_base = np.asarray(pose_base.position_m), np.asarray(pose_base.closing_axis)
    first_arm, first_position, _ = grasp_target(scene, position_base, closing_base)
    before = _before(scene, first_position)
    misses: list[str] = []
    for arm in (first_arm, OTHER_ARM[first_arm]):
        arm, position, rotation = grasp_target(scene, position_base, closing_base, arm)
        parked = scene.targets[arm]
        if preshape_m is None:
            scene.gripper_action[arm] = -1.0
        else:
            scene.preshape(arm, preshape_m)
        error = _move(
            scene, arm, position + np.array([0.0, 0.0, PRE_GRASP_M]), rotation, steps=30, settle=30, correct="full"
        )
        if error <= REACH_TOLERANCE_M:
            outcome = _grasp_from_above(scene, arm, position, rotation, before)
            if misses:
                outcome.detail = f"{misses[0]}; the {arm} arm: {outcome.detail}"
            return outcome
        misses.append(f"the {arm} arm's pre-grasp missed by {error * 100:.1f} cm")
        _move(scene, arm, parked[0], parked[1], steps=30, settle=0)
    outcome = Outcome("unreachable", arm=first_arm, target_world=[float(v) for v in position], detail="; ".join(misses))
    outcome.steps = int(scene.env.timestep)
    if before.several:
        outcome.aimed, outcome.lifted, outcome.judged = before.aimed, (), before.aimed
    return outcome


def _grasp_from_above(scene, arm: str, position, rotation, before: _Before) -> Outcome:
    """From the pre-grasp: descend to ``position`` (the grip site's, world), close, lift, hold, and judge."""
    env = scene.env
    gripper = scene.gripper_models[arm]
    table_geoms = ["table_collision"]
    outcome = Outcome("miss", arm=arm, target_world=[float(v) for v in position])
    if before.several:
        outcome.aimed, outcome.lifted, outcome.judged = before.aimed, (), before.aimed
    touched_table = []

    def watch() -> None:
        if env.check_contact(gripper, table_geoms):
            touched_table.append(True)

    error = _move(scene, arm, position, rotation, steps=20, settle=60, watch=watch, correct="lateral")
    outcome.reach_error_m = float(error)
    aimed = before.aimed
    pushed = float(np.linalg.norm((_positions(scene, before)[aimed] - before.positions[aimed])[:2]))
    if touched_table:
        outcome.cause, outcome.detail = "collision", "the gripper touched the table on the way down"
        return outcome
    if pushed > PUSH_TOLERANCE_M:
        outcome.cause, outcome.detail = "collision", f"the fingers pushed the object {pushed * 100:.1f} cm"
        return outcome
    disturbed = _disturbed(scene, before)
    if disturbed is not None:
        outcome.cause, outcome.detail = "collision", disturbed
        return outcome
    if error > REACH_TOLERANCE_M:
        outcome.cause, outcome.detail = "unreachable", f"grasp pose missed by {error * 100:.1f} cm"
        return outcome

    scene.gripper_action[arm] = 1.0
    scene.hold(int(CLOSE_STEPS))
    held = [between_fingers(env, gripper, model) for model in before.models]
    outcome.grasped_after_close = any(held)
    _move(
        scene, arm, position + np.array([0.0, 0.0, LIFT_M]), rotation, steps=int(LIFT_STEPS), settle=10, correct="carry"
    )
    scene.hold(20)
    rises = _positions(scene, before)[:, 2] - before.positions[:, 2]
    between = [between_fingers(env, gripper, model) for model in before.models]
    lifted = [k for k in range(len(before.models)) if between[k] and rises[k] >= MIN_LIFT_M]
    if lifted:
        judged = max(lifted, key=lambda k: rises[k])
    elif any(held):
        judged = max((k for k in range(len(held)) if held[k]), key=lambda k: rises[k])
    else:
        judged = aimed
    outcome.lift_m = float(rises[judged])
    outcome.between_fingers = between[judged]
    outcome.held_by_pads = bool(env._check_grasp(gripper=gripper, object_geoms=before.models[judged]))
    outcome.steps = int(env.timestep)
    if before.several:
        outcome.lifted, outcome.judged = tuple(lifted), judged
    if lifted:
        pads = "" if outcome.held_by_pads else " (above the pads)"
        outcome.cause, outcome.detail = "success", f"lifted {outcome.lift_m * 100:.1f} cm and held{pads}"
    elif outcome.grasped_after_close or outcome.lift_m > 0.02:
        outcome.cause = "slip"
        outcome.detail = f"held after closing, lost by the end of the hold (rise {outcome.lift_m * 100:.1f} cm)"
    else:
        outcome.detail = "the fingers closed without the object between them"
    return outcome


#: How high (world z, metres) an arm rises, at least, before it swings back to its park after an attempt: above
#: the tallest object (the cereal box, ~0.13 m) with room for the fingers.
RETREAT_Z = TABLE_TOP_Z + 0.25


def retreat(scene) -> None:
    """After an attempt on a cluttered table: both grippers open, and each arm away from its park (the scene's
    ``parked``: grip site position and rotation at the reset) rises straight up to :data:`RETREAT_Z` (or stays
    higher), then goes back to its park; the objects settle meanwhile."""
    for arm in ("right", "left"):
        scene.gripper_action[arm] = -1.0
    scene.hold(int(CLOSE_STEPS))
    for arm in ("right", "left"):
        park_position, park_rotation = scene.parked[arm]
        position, _ = scene.eef_pose(arm)
        if np.linalg.norm(position - park_position) < REACH_TOLERANCE_M:
            continue
        rotation = scene.targets[arm][1]
        above = np.array([position[0], position[1], max(position[2], RETREAT_Z)])
        _move(scene, arm, above, rotation, steps=15, settle=10, correct="carry")
        _move(scene, arm, park_position, park_rotation, steps=30, settle=30)
