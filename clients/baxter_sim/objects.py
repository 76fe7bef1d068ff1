"""The seeded set of objects the simulated Baxter is asked to grasp: robosuite's primitives with a random size and
colour, and its scanned household objects (fixed meshes) with a random pose only.

Every size here is what Baxter's electric gripper (0.0145–0.079 m between the pads) can close on along at least
one horizontal axis; the mesh objects' sizes are robosuite's own (``robosuite/models/assets/objects/*.xml``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Every kind an episode may draw, with equal probability.
KINDS = ("box", "cylinder", "can", "bottle", "cereal", "milk", "lemon", "bread")

#: Half-extents of a box, metres: x, y in [0.015, 0.03] (a 3–6 cm footprint), z in [0.02, 0.045].
BOX_HALF_MIN = (0.015, 0.015, 0.02)
BOX_HALF_MAX = (0.03, 0.03, 0.045)
#: A cylinder's radius and half-height, metres.
CYLINDER_MIN = (0.015, 0.02)
CYLINDER_MAX = (0.03, 0.045)


@dataclass(frozen=True)
class ObjectSpec:
    """One episode's object: its ``kind``, and for a primitive its robosuite ``size`` (metres; a box's half-extents,
    a cylinder's radius and half-height) and ``rgba`` colour (each in [0, 1])."""

    kind: str
    size: tuple[float, ...] | None = None
    rgba: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown object kind {self.kind!r}; known: {', '.join(KINDS)}")
        if self.kind in ("box", "cylinder") and (self.size is None or self.rgba is None):
            raise ValueError(f"a {self.kind} needs its size and rgba")

    def to_json(self) -> dict[str, object]:
        return {"kind": self.kind, "size": self.size, "rgba": self.rgba}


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
