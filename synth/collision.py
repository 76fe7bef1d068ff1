"""A parallel gripper's fingers and palm as boxes, and whether a top-down grasp collides (numpy only).

Grasp frame (metres, built from the contacts in world, z up, the table the plane z = ``table_z``):

* ``s`` along the closing axis ``a`` (c₁ → c₂), 0 at the contacts' midpoint: the contacts sit at s = ∓width/2;
* ``v`` along the approach ``e``, the direction ⟂ ``a`` nearest straight down (so a gripper whose axis is within
  20° of the table comes down within 20° of vertical), positive *downwards*, 0 at the midpoint;
* ``u`` along the plates, ``b = a × e``.

Open to ``opening`` (the label's: width + margin, at most ``max_opening_m``), each finger is a box
``finger_thickness_m`` thick outside s = ±opening/2, ``plate_width_m`` wide in u, ``finger_depth_m`` long in v from
its tip; the tips reach ``reach_m`` below the contacts, less where the table is nearer (never closer to it than
``table_clearance_m``), and a grasp whose pads would then overlap the contacts by less than ``min_pad_overlap_m``
collides with the table. The palm is a box above the fingers across the whole open hand.

Against point samples of the surfaces (:meth:`synth.meshes.TriMesh.sample_surface`): a grasp collides when the
grasped object has a point in a finger's path *outside* its contact (more than ``contact_tolerance_m`` beyond
it: the finger would touch there first), when another object has a point anywhere between or in the fingers, or
any object has one in the palm.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

#: Reasons a grasp fails the check, as :func:`check_grasps` codes them.
FREE, TABLE, OWN, OTHER, PALM = 0, 1, 2, 3, 4
REASONS = {FREE: "free", TABLE: "table", OWN: "own_object", OTHER: "other_object", PALM: "palm"}
CHUNK = 128  # grasps checked at once


@dataclass(frozen=True)
class GripperGeometry:
    """A parallel gripper, metres. ``min_opening_m``/``max_opening_m``: the pads' closest and widest spacing;
    ``plate_width_m``: a pad across the closing axis; ``finger_depth_m``: a finger's length along the approach;
    the rest (finger thickness, palm, reach and clearances) are this engine's assumptions, not the maker's."""

    name: str
    min_opening_m: float
    max_opening_m: float
    plate_width_m: float
    finger_depth_m: float
    finger_thickness_m: float = 0.01
    palm_depth_m: float = 0.03
    palm_width_m: float = 0.05
    reach_m: float = 0.012
    table_clearance_m: float = 0.001
    min_pad_overlap_m: float = 0.002
    contact_tolerance_m: float = 0.002

    #: (min opening, max opening, plate width, finger depth), copied from ``app/core/gripper.py`` (the engine may
    #: not import ``app``): robosuite's ``rethink_gripper.xml`` for Baxter over its finger joints' range; the other
    #: two approximate. ``baxter_sim`` is the same gripper as the simulated Baxter moves it with robosuite's ranges
    #: (``--finger-ranges robosuite``; the scene's default is now the joints', ``rethink_electric``'s): the xml gives
    #: each finger's actuator the other's control range, so the fingers travel only ±0.0115 m and the pads stand
    #: 1.34–5.96 cm apart (measured from the pad geoms in ``clients/baxter_sim``'s scene).
    PRESETS: ClassVar[dict[str, tuple[float, float, float, float]]] = {
        "rethink_electric": (0.0145, 0.079, 0.008, 0.075),
        "baxter_sim": (0.0134, 0.0596, 0.008, 0.075),
        "robotiq_2f85": (0.0, 0.085, 0.022, 0.038),
        "franka_hand": (0.0, 0.08, 0.02, 0.045),
    }

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_opening_m < self.max_opening_m <= 0.5:
            raise ValueError(f"gripper openings must satisfy 0 <= min < max <= 0.5 m, got {self.as_dict()}")
        for key, value in self.as_dict().items():
            if key != "name" and not (isinstance(value, float | int) and 0.0 <= value <= 0.5):
                raise ValueError(f"gripper {key} must be in [0, 0.5] m, got {value!r}")

    @classmethod
    def preset(cls, name: str) -> GripperGeometry:
        try:
            low, high, plate, depth = cls.PRESETS[name]
        except KeyError:
            raise ValueError(f"unknown gripper {name!r}; known: {', '.join(sorted(cls.PRESETS))}") from None
        return cls(name, low, high, plate, depth)

    def as_dict(self) -> dict[str, float | str]:
        return asdict(self)


@dataclass(frozen=True)
class GraspFrames:
    """(n, 3) each: ``centre`` (midpoint of the contacts), unit ``axis`` (a), ``approach`` (e, downwards), ``plate``
    (b); world frame, metres."""

    centre: NDArray[np.float64]
    axis: NDArray[np.float64]
    approach: NDArray[np.float64]
    plate: NDArray[np.float64]


def grasp_frames(c1: NDArray[np.float64], c2: NDArray[np.float64]) -> GraspFrames:
    """The grasp frames of contact pairs (n, 3) each (world, z up); an axis must not be vertical."""
    axis = (c2 - c1) / np.linalg.norm(c2 - c1, axis=1, keepdims=True)
    down = np.array([0.0, 0.0, -1.0])
    approach = down - (axis @ down)[:, None] * axis
    approach /= np.linalg.norm(approach, axis=1, keepdims=True)
    return GraspFrames(0.5 * (c1 + c2), axis, approach, np.cross(axis, approach))


def check_grasps(
    frames: GraspFrames,
    width: NDArray[np.float64],
    opening: NDArray[np.float64],
    gripper: GripperGeometry,
    own_points: NDArray[np.float64],
    other_points: NDArray[np.float64],
    table_z: float,
) -> NDArray[np.int64]:
    """A reason code (n,) per grasp (:data:`REASONS`; ``FREE`` = no collision). ``width``/``opening`` (n,) metres;
    ``own_points`` (p, 3) on the grasped object, ``other_points`` (q, 3) on the others, world frame."""
    n = len(width)
    if n > CHUNK:  # bound the (grasps × points) temporaries
        parts = [
            check_grasps(
                GraspFrames(*(getattr(frames, k)[i : i + CHUNK] for k in ("centre", "axis", "approach", "plate"))),
                width[i : i + CHUNK], opening[i : i + CHUNK], gripper, own_points, other_points, table_z,
            )
            for i in range(0, n, CHUNK)
        ]  # fmt: skip
        return np.concatenate(parts)
    reason = np.full(n, FREE, dtype=np.int64)
    if n == 0:
        return reason
    g = gripper
    half_open = opening / 2
    outer = half_open + g.finger_thickness_m
    # The table: the fingers' lowest corner is at centre_z + outer·|a_z| lower, and the tips go v_tip further down.
    descent = -frames.approach[:, 2]  # how far down one metre along the approach goes (> 0)
    room = (frames.centre[:, 2] - outer * np.abs(frames.axis[:, 2]) - table_z - g.table_clearance_m) / descent
    tip = np.minimum(g.reach_m, room)
    reason[tip < g.min_pad_overlap_m] = TABLE
    top = tip - g.finger_depth_m  # the fingers' upper end (v), where the palm begins
    half_plate = g.plate_width_m / 2
    for points, own in ((own_points, True), (other_points, False)):
        if not len(points):
            continue
        # Each point's grasp-frame coordinates, (n, p): (p − c)·a as one matrix product.
        s, u, v = (
            direction @ points.T - np.einsum("nk,nk->n", direction, frames.centre)[:, None]
            for direction in (frames.axis, frames.plate, frames.approach)
        )
        in_palm = (v >= (top - g.palm_depth_m)[:, None]) & (v < top[:, None]) & (np.abs(u) <= g.palm_width_m / 2)
        in_palm &= np.abs(s) <= g.max_opening_m / 2 + g.finger_thickness_m
        along = (v >= top[:, None]) & (v <= tip[:, None]) & (np.abs(u) <= half_plate)
        if own:
            beyond = np.abs(s) > (width / 2 + g.contact_tolerance_m)[:, None]
            hit = (along & beyond & (np.abs(s) <= outer[:, None])).any(axis=1)
            code = OWN
        else:
            hit = (along & (np.abs(s) <= outer[:, None])).any(axis=1)
            code = OTHER
        reason[(reason == FREE) & hit] = code
        reason[(reason == FREE) & in_palm.any(axis=1)] = PALM
    return reason
