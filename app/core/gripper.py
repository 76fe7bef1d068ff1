"""A parallel-plate gripper in metres, and its size in pixels at a depth.

A grasp rectangle's **opening** is how far the plates are apart before they close (at most the gripper's
``max_opening_m``); its **jaw** is the plate's width across the closing axis (``plate_width_m``). Under a pinhole
camera a length L metres at camera z metres, parallel to the image plane, spans ``L · f / z`` pixels (f the focal
length in pixels), so a gripper converts to pixels at the depth of the object it is to hold:
:func:`metres_to_px` and :func:`px_to_metres` are inverses of each other.

Presets (``Gripper.preset(name)``):

* ``rethink_electric`` — Rethink Robotics' electric parallel gripper as robosuite 1.5 models it for Baxter
  (``rethink_gripper.xml``): the fingertip pads are 0.0145–0.079 m apart over the finger joints' range, 0.008 m
  wide, on fingers 0.075 m long. Its position actuators have each other's control ranges, so robosuite's fingers
  reach only 0.0134–0.0596 m; the simulated robot ranges each as its own joint by default and sends the span its
  fingers reach as JSON (``clients/robot_client.py``).
* ``robotiq_2f85`` — Robotiq 2F-85: 0–0.085 m stroke (its name); pads taken as 0.022 m wide and fingers as
  0.038 m deep (approximate: measure yours).
* ``franka_hand`` — Franka Emika Hand: 0–0.08 m; pads taken as 0.02 m wide, fingers as 0.045 m deep (approximate).

Without a gripper the service proposes the grasps its training labels would: the model records the opening and
jaw sizes of its training positives (:mod:`app.core.search`).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from typing import ClassVar

from app.errors import GripperError

#: Plausible bounds for any gripper's sizes, metres (the opening, the plate, the fingers): a request outside them is
#: a unit mistake (millimetres, say).
MIN_PLATE_M = 0.001
MAX_OPENING_M = 0.5
#: The longest gripper description :func:`parse_gripper` reads, characters (a JSON object of four numbers needs
#: ~120), and the keys of its JSON form.
MAX_GRIPPER_TEXT = 400
GRIPPER_KEYS = (
    "max_opening_m",
    "plate_width_m",
    "finger_depth_m",
    "min_opening_m",
    "finger_thickness_m",
    "hand_length_m",
    "hand_width_m",
    "hand_above_tips_m",
)
#: The optional sizes, metres, each checked as a plate's is (:data:`MIN_PLATE_M` to :data:`MAX_OPENING_M`).
OPTIONAL_SIZES = ("finger_depth_m", "finger_thickness_m", "hand_length_m", "hand_width_m", "hand_above_tips_m")
#: The hand's sizes, all given or none.
HAND_SIZES = ("hand_length_m", "hand_width_m", "hand_above_tips_m")


@dataclass(frozen=True, slots=True)
class Gripper:
    """A parallel-plate gripper: the widest opening and the plate width in metres, optionally the fingers' depth
    (how far they reach past the grasp point along the approach), the narrowest opening, and the fingers'
    thickness along the closing axis, outward from the pads' faces (how far past the opening each finger's body
    reaches; ``None``: the checks' default, :attr:`app.core.grasp_checks.CheckConfig.finger_thickness_m`), and the
    **hand** above the fingers (the palm and the fingers' roots, what comes down behind them): its length along the
    closing axis, its width across it, and how far its lowest point is above the fingertips (all three or none;
    ``None``: the hand is not checked, :mod:`app.core.hand_volume`)."""

    max_opening_m: float
    plate_width_m: float
    finger_depth_m: float | None = None
    min_opening_m: float = 0.0
    name: str = "custom"
    finger_thickness_m: float | None = None
    hand_length_m: float | None = None
    hand_width_m: float | None = None
    hand_above_tips_m: float | None = None

    PRESETS: ClassVar[dict[str, tuple[float, float, float | None, float]]] = {
        "rethink_electric": (0.079, 0.008, 0.075, 0.0145),
        "robotiq_2f85": (0.085, 0.022, 0.038, 0.0),
        "franka_hand": (0.08, 0.02, 0.045, 0.0),
    }

    def __post_init__(self) -> None:
        values = {"max_opening_m": self.max_opening_m, "plate_width_m": self.plate_width_m}
        values["min_opening_m"] = self.min_opening_m
        for key in OPTIONAL_SIZES:
            if getattr(self, key) is not None:
                values[key] = getattr(self, key)
        for key, value in values.items():
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise GripperError(f"gripper {key} must be a finite number of metres, got {value!r}")
        if not MIN_PLATE_M <= self.max_opening_m <= MAX_OPENING_M:
            raise GripperError(
                f"gripper max_opening_m must be in [{MIN_PLATE_M}, {MAX_OPENING_M}] m, got {self.max_opening_m}"
            )
        if not MIN_PLATE_M <= self.plate_width_m <= MAX_OPENING_M:
            raise GripperError(
                f"gripper plate_width_m must be in [{MIN_PLATE_M}, {MAX_OPENING_M}] m, got {self.plate_width_m}"
            )
        if not 0.0 <= self.min_opening_m < self.max_opening_m:
            raise GripperError(
                f"gripper min_opening_m must be in [0, max_opening_m), got {self.min_opening_m} "
                f"(max {self.max_opening_m})"
            )
        for key in OPTIONAL_SIZES:
            value = getattr(self, key)
            if value is not None and not MIN_PLATE_M <= value <= MAX_OPENING_M:
                raise GripperError(f"gripper {key} must be in [{MIN_PLATE_M}, {MAX_OPENING_M}] m, got {value}")
        given = [key for key in HAND_SIZES if getattr(self, key) is not None]
        if given and len(given) < len(HAND_SIZES):
            raise GripperError(f"gripper: the hand needs all of {', '.join(HAND_SIZES)}, got only {', '.join(given)}")

    @property
    def has_hand(self) -> bool:
        """Whether the gripper gives its hand's sizes."""
        return self.hand_length_m is not None

    @classmethod
    def preset(cls, name: str) -> Gripper:
        """A named gripper (see the module docstring); unknown names raise :class:`GripperError`."""
        try:
            max_opening, plate, depth, min_opening = cls.PRESETS[name]
        except KeyError:
            known = ", ".join(sorted(cls.PRESETS))
            raise GripperError(f"unknown gripper preset {name!r}; known presets: {known}") from None
        return cls(max_opening, plate, depth, min_opening, name=name)

    def as_dict(self) -> dict[str, float | str | None]:
        """Plain-data form (for responses)."""
        return {
            "name": self.name,
            "max_opening_m": self.max_opening_m,
            "min_opening_m": self.min_opening_m,
            "plate_width_m": self.plate_width_m,
            "finger_depth_m": self.finger_depth_m,
            "finger_thickness_m": self.finger_thickness_m,
            "hand_length_m": self.hand_length_m,
            "hand_width_m": self.hand_width_m,
            "hand_above_tips_m": self.hand_above_tips_m,
        }


def parse_gripper(text: str | None) -> Gripper | None:
    """A preset name (``rethink_electric``) or a JSON object with ``max_opening_m`` and ``plate_width_m`` (metres),
    optionally ``finger_depth_m``, ``min_opening_m``, ``finger_thickness_m`` and the hand's ``hand_length_m``,
    ``hand_width_m`` and ``hand_above_tips_m`` (all three or none); unknown keys, non-numbers and
    implausible sizes are refused (:class:`GripperError`)."""
    if text is None or not text.strip():
        return None
    text = text.strip()
    if len(text) > MAX_GRIPPER_TEXT:
        raise GripperError(f"gripper description is longer than {MAX_GRIPPER_TEXT} characters")
    if re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", text):
        return Gripper.preset(text)
    try:
        values = json.loads(text)
    except (ValueError, RecursionError) as error:
        raise GripperError(f"gripper: not a preset name or a JSON object ({error})") from None
    if not isinstance(values, dict):
        raise GripperError(f"gripper: expected a JSON object with {', '.join(GRIPPER_KEYS)}, got {text!r}")
    unknown = sorted(set(values) - set(GRIPPER_KEYS))
    if unknown:
        raise GripperError(f"gripper: unknown keys {unknown}; known: {', '.join(GRIPPER_KEYS)}")
    missing = [key for key in ("max_opening_m", "plate_width_m") if key not in values]
    if missing:
        raise GripperError(f"gripper: missing {', '.join(missing)} (metres)")
    for key, value in values.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise GripperError(f"gripper {key} must be a number of metres, got {value!r}")
    return Gripper(**{key: float(value) for key, value in values.items()})


def metres_to_px(length_m: float, depth_m: float, focal_px: float) -> float:
    """Pixels spanned by ``length_m`` parallel to the image plane at camera z ``depth_m`` (pinhole, focal length
    ``focal_px``)."""
    if not (depth_m > 0 and focal_px > 0 and math.isfinite(depth_m) and math.isfinite(focal_px)):
        raise ValueError(f"depth and focal length must be positive, got {depth_m} m and {focal_px} px")
    return length_m * focal_px / depth_m


def px_to_metres(length_px: float, depth_m: float, focal_px: float) -> float:
    """The inverse of :func:`metres_to_px`."""
    if not (depth_m > 0 and focal_px > 0 and math.isfinite(depth_m) and math.isfinite(focal_px)):
        raise ValueError(f"depth and focal length must be positive, got {depth_m} m and {focal_px} px")
    return length_px * depth_m / focal_px
