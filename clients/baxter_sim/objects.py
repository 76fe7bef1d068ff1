"""The seeded set of objects the simulated Baxter is asked to grasp: robosuite's primitives with a random size and
colour, and its scanned household objects (fixed meshes) with a random pose only; and, on a cluttered table, where
each object after the first stands (:func:`place_beside`).

Every size here is what Baxter's electric gripper (0.0145–0.079 m between the pads) can close on along at least
one horizontal axis; the mesh objects' sizes are robosuite's own (``robosuite/models/assets/objects/*.xml``).

On a table of several objects the first is placed as a lone object is (uniformly in the scene's placement range,
a uniform yaw); every later one beside an earlier one, :data:`NEIGHBOUR_GAP_M` from it, measured between their
collision geoms by MuJoCo itself (``mj_geomDistance``: a mesh's convex hull, not a bounding circle, which would
leave a box's faces centimetres apart), so that every object has a neighbour it touches or nearly touches.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: Every kind an episode may draw, with equal probability.
KINDS = ("box", "cylinder", "can", "bottle", "cereal", "milk", "lemon", "bread")

#: The most objects one table holds (``--objects-per-scene``).
MAX_OBJECTS_PER_SCENE = 4
#: The gap (metres, between collision geoms) that a later object of a cluttered table is placed at from the earlier
#: one it stands beside: drawn uniformly, so neighbours touch or nearly touch and a finger rarely fits between them.
NEIGHBOUR_GAP_M = (0.001, 0.005)
#: Draws (anchor, heading, yaw, gap) tried for one later object before the table is refused as too crowded.
PLACEMENT_TRIES = 200

#: Half-extents of a box, metres: x, y in [0.015, 0.03] (a 3–6 cm footprint), z in [0.02, 0.045].
BOX_HALF_MIN = (0.015, 0.015, 0.02)
BOX_HALF_MAX = (0.03, 0.03, 0.045)
#: A cylinder's radius and half-height, metres.
CYLINDER_MIN = (0.015, 0.02)
CYLINDER_MAX = (0.03, 0.045)


#: The kind of an object built from given primitive pieces (a synthetic frame's object; never drawn).
COMPOSITE = "composite"
#: The primitive pieces a composite object may hold, with MuJoCo's sizes (a box's half sides; a cylinder's or a
#: capsule's radius and half length along its z).
PIECE_KINDS = ("box", "cylinder", "capsule")


@dataclass(frozen=True)
class Piece:
    """One primitive of a composite object, in the object's frame: ``kind``, MuJoCo ``size``, ``pos`` (metres) and
    ``quat_wxyz``."""

    kind: str
    size: tuple[float, ...]
    pos: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]

    def __post_init__(self) -> None:
        if self.kind not in PIECE_KINDS or len(self.size) != (3 if self.kind == "box" else 2):
            raise ValueError(f"a piece is a box (3 half sides) or a cylinder or capsule (2 sizes), got {self}")
        if not all(v > 0 for v in self.size):
            raise ValueError(f"a piece's sizes must be positive, got {self.size}")

    def half_extent(self) -> float:
        """The radius of a sphere about its centre that holds it (metres)."""
        if self.kind == "box":
            return float(np.linalg.norm(self.size))
        radius, half = self.size
        return float(np.hypot(radius, half) if self.kind == "cylinder" else radius + half)


@dataclass(frozen=True)
class ObjectSpec:
    """One episode's object: its ``kind``, and for a primitive its robosuite ``size`` (metres; a box's half-extents,
    a cylinder's radius and half-height) and ``rgba`` colour (each in [0, 1]); a ``composite`` (a synthetic frame's
    object, :mod:`clients.baxter_sim.label_trials`) has its ``pieces``, ``mass_kg`` and ``friction`` instead of a
    size."""

    kind: str
    size: tuple[float, ...] | None = None
    rgba: tuple[float, float, float, float] | None = None
    pieces: tuple[Piece, ...] | None = None
    mass_kg: float | None = None
    friction: float | None = None

    def __post_init__(self) -> None:
        if self.kind == COMPOSITE:
            if not self.pieces or self.mass_kg is None or self.mass_kg <= 0 or self.friction is None:
                raise ValueError("a composite object needs its pieces, a positive mass and a friction")
            return
        if self.kind not in KINDS:
            raise ValueError(f"unknown object kind {self.kind!r}; known: {', '.join(KINDS)}, {COMPOSITE}")
        if self.kind in ("box", "cylinder") and (self.size is None or self.rgba is None):
            raise ValueError(f"a {self.kind} needs its size and rgba")

    def to_json(self) -> dict[str, object]:
        if self.kind == COMPOSITE:
            assert self.pieces is not None
            pieces = [{"kind": p.kind, "size": p.size, "pos": p.pos, "quat_wxyz": p.quat_wxyz} for p in self.pieces]
            return {"kind": self.kind, "pieces": pieces, "mass_kg": self.mass_kg, "friction": self.friction}
        return {"kind": self.kind, "size": self.size, "rgba": self.rgba}


def piece_volume_m3(piece: Piece) -> float:
    """A piece's volume (cubic metres)."""
    if piece.kind == "box":
        return float(8 * np.prod(piece.size))
    radius, half = piece.size
    cylinder = np.pi * radius**2 * 2 * half
    return float(cylinder if piece.kind == "cylinder" else cylinder + 4 / 3 * np.pi * radius**3)


def _composite(spec: ObjectSpec, name: str):
    """robosuite's ``CompositeObject`` of ``spec``'s pieces, its density set so that its mass is ``spec.mass_kg``
    (the pieces' volumes summed: the synthetic engine's pieces do not overlap, but for a ring's chain of capsules
    whose ends do, a little)."""
    from robosuite.models.objects import CompositeObject

    assert spec.pieces is not None and spec.mass_kg is not None and spec.friction is not None
    reach = max(float(np.linalg.norm(p.pos)) + p.half_extent() for p in spec.pieces)
    density = spec.mass_kg / sum(piece_volume_m3(p) for p in spec.pieces)
    return CompositeObject(
        name=name,
        total_size=[reach, reach, reach],
        geom_types=[p.kind for p in spec.pieces],
        geom_sizes=[list(p.size) for p in spec.pieces],
        geom_locations=[list(p.pos) for p in spec.pieces],
        geom_quats=[list(p.quat_wxyz) for p in spec.pieces],
        geom_frictions=[[spec.friction, 0.005, 0.0001]] * len(spec.pieces),
        rgba=list(spec.rgba or (0.8, 0.5, 0.2, 1.0)),
        density=density,
        locations_relative_to_center=True,
    )


def draw_object(rng: np.random.Generator) -> ObjectSpec:
    """A kind drawn uniformly from :data:`KINDS`, with a random size and a saturated random colour for primitives."""
    kind = str(rng.choice(KINDS))
    if kind not in ("box", "cylinder"):
        return ObjectSpec(kind)
    low, high = (BOX_HALF_MIN, BOX_HALF_MAX) if kind == "box" else (CYLINDER_MIN, CYLINDER_MAX)
    size = tuple(round(float(v), 4) for v in rng.uniform(low, high))
    # Colour: a random hue at full saturation and value, so the object always stands out from the pale table.
    hue = float(rng.uniform(0.0, 6.0))
    channel = [max(0.0, min(1.0, abs((hue - shift) % 6.0 - 3.0) - 1.0)) for shift in (0.0, 4.0, 2.0)]
    rgba = (round(channel[0], 3), round(channel[1], 3), round(channel[2], 3), 1.0)
    return ObjectSpec(kind, size, rgba)  # type: ignore[arg-type]


def make_object(spec: ObjectSpec, name: str = "target"):
    """The robosuite ``MujocoObject`` for ``spec`` (imported here: robosuite lives only in the sim's venv)."""
    from robosuite.models.objects import (
        BottleObject,
        BoxObject,
        BreadObject,
        CanObject,
        CerealObject,
        CylinderObject,
        LemonObject,
        MilkObject,
    )

    if spec.kind == COMPOSITE:
        return _composite(spec, name)
    if spec.kind == "box":
        return BoxObject(name=name, size=list(spec.size), rgba=list(spec.rgba), density=300)
    if spec.kind == "cylinder":
        return CylinderObject(
            name=name, size=list(spec.size), rgba=list(spec.rgba), density=300, friction=[1, 0.01, 0.001]
        )
    meshes = {
        "can": CanObject,
        "bottle": BottleObject,
        "cereal": CerealObject,
        "milk": MilkObject,
        "lemon": LemonObject,
        "bread": BreadObject,
    }
    return meshes[spec.kind](name=name)


def object_name(index: int) -> str:
    """The MuJoCo name of a table's ``index``-th object: ``target`` for the first (a lone object's name, which
    robosuite's ``Lift`` references), ``object1``, ``object2``, … after it."""
    return "target" if index == 0 else f"object{index}"


def _geom_ids(sim, obj) -> list[int]:
    return [sim.model.geom_name2id(name) for name in obj.contact_geoms]


def distance_m(sim, first, second) -> float:
    """The signed distance (metres; negative where they overlap) between two objects' collision geoms at the sim's
    current kinematics, as far as 0.5 m (beyond that, 0.5)."""
    import mujoco

    fromto = np.zeros(6)
    model, data = sim.model._model, sim.data._data
    return min(
        mujoco.mj_geomDistance(model, data, a, b, 0.5, fromto)
        for a in _geom_ids(sim, first)
        for b in _geom_ids(sim, second)
    )


def nearest_gaps_m(sim, objects: Sequence[Any]) -> list[float]:
    """Each object's distance (metres, between collision geoms) to its nearest other object; ``[]`` for one."""
    if len(objects) < 2:
        return []
    return [min(distance_m(sim, a, b) for b in objects if b is not a) for a in objects]


def _put(sim, obj, xy: NDArray[np.float64], yaw_rad: float, bottom_z: float) -> None:
    """Stand ``obj`` upright at world ``xy``, turned ``yaw_rad`` about z, its bottom at ``bottom_z``."""
    import mujoco

    z = bottom_z - obj.bottom_offset[-1]
    pose = [xy[0], xy[1], z, np.cos(yaw_rad / 2), 0.0, 0.0, np.sin(yaw_rad / 2)]  # (x, y, z, w, x, y, z)
    sim.data.set_joint_qpos(obj.joints[0], np.array(pose))
    mujoco.mj_kinematics(sim.model._model, sim.data._data)


def place_beside(
    sim,
    objects: Sequence[Any],
    rng: np.random.Generator,
    *,
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    bottom_z: float,
) -> None:
    """Place ``objects[1:]`` (``objects[0]`` is placed already), each beside an earlier one.

    For each: an earlier object (the anchor), a heading (from the anchor's centre), a yaw and a gap from
    :data:`NEIGHBOUR_GAP_M` are drawn from ``rng``; the object slides out along the heading (bisection) to the
    point where it is that gap from the anchor. The place is kept when its centre lies in ``x_range`` × ``y_range``
    (world metres: where both arms reach) and it keeps that gap's lower bound from every other placed object;
    else the next draw is tried. ``bottom_z`` is the world height of each object's bottom (the table top plus the
    drop robosuite's sampler leaves). Raises ``RuntimeError`` after :data:`PLACEMENT_TRIES` draws.
    """
    import mujoco

    mujoco.mj_kinematics(sim.model._model, sim.data._data)  # the bodies where their joints were just set
    for index in range(1, len(objects)):
        obj, placed = objects[index], objects[:index]
        for _ in range(PLACEMENT_TRIES):
            anchor = placed[int(rng.integers(index))]
            heading = rng.uniform(0.0, 2 * np.pi)
            yaw = float(rng.uniform(0.0, 2 * np.pi))
            gap = float(rng.uniform(*NEIGHBOUR_GAP_M))
            origin = np.array(sim.data.get_body_xpos(anchor.root_body)[:2])
            direction = np.array([np.cos(heading), np.sin(heading)])
            low, high = 0.0, anchor.horizontal_radius + obj.horizontal_radius + gap + 0.01
            for _ in range(30):  # the distance grows with the slide: convex hulls, sliding apart
                middle = (low + high) / 2
                _put(sim, obj, origin + middle * direction, yaw, bottom_z)
                low, high = (middle, high) if distance_m(sim, obj, anchor) < gap else (low, middle)
            centre = origin + high * direction
            _put(sim, obj, centre, yaw, bottom_z)
            inside = x_range[0] <= centre[0] <= x_range[1] and y_range[0] <= centre[1] <= y_range[1]
            beside = abs(distance_m(sim, obj, anchor) - gap) < 5e-4  # not so where a slide never met the anchor
            if inside and beside and min(distance_m(sim, obj, other) for other in placed) >= NEIGHBOUR_GAP_M[0] * 0.99:
                break
        else:
            raise RuntimeError(f"no place beside the others for object {index} in {PLACEMENT_TRIES} draws")
