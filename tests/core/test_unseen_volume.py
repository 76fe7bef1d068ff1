"""What the camera cannot see of the fingers' way down (app/core/unseen_volume.py): ray-cast boxes seen at 30°
(tests/scene_geometry.py), where a tall box in front of a low one hides the space one finger goes down into."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.finger_volume import FingerGeometry
from app.core.grasp_checks import CheckConfig, check_grasps
from app.core.gripper import Gripper
from app.core.strip_profile import ObjectShape
from app.core.unseen_volume import SAMPLES_ACROSS, finger_samples
from tests.scene_geometry import Box, box_scene, pixel_of, px_per_m

RETHINK = Gripper.preset("rethink_electric")
TILT_DEG = 30.0
#: The low box the grasp is on: 4 cm along x, 3 cm along y (the closing axis), 4 cm high, at y = 5 cm. The camera
#: stands on the −y side, so what lies at smaller y is in front of it.
TARGET = Box((0.0, 0.05), (0.04, 0.03), 0.04)


def _check(boxes: list[Box], config: CheckConfig | None = None):
    frame, labels = box_scene(boxes, tilt_deg=TILT_DEG)
    x, y = pixel_of((0.0, 0.05, TARGET.height_m), tilt_deg=TILT_DEG)
    depth = float(frame.depth_m[round(y), round(x)])
    # Closing along world y, which the tilted camera's image rows follow: 3 cm of box and some table.
    rectangle = np.array([[x, y, math.pi / 2 - 1e-9, 0.045 * px_per_m(depth), 0.008 * px_per_m(depth)]])
    return check_grasps(frame, ObjectShape.of(labels == 1), labels > 0, rectangle, RETHINK, config).checks[0]


def test_a_tall_box_in_front_hides_the_near_fingers_way_down_and_only_that() -> None:
    # 10 cm high, its back face 1 cm in front of where the near finger goes down (y 0.05 to 1.05 cm): from the
    # camera it hides the space behind it up to 7-8 cm high there, and none of the far finger's box.
    tall = Box((0.0, -0.02), (0.12, 0.02), 0.10)
    hidden = _check([TARGET, tall])
    assert hidden.unseen_share is not None
    assert 0.3 <= hidden.unseen_share <= 0.5  # one finger of two, most of its samples
    # The fingers' volumes hold no seen point: the check that reads only what the camera sees passes it.
    assert hidden.finger_volume_clearance_m is None or hidden.finger_volume_clearance_m > 0
    assert hidden.vetoed is None
    # The same tall box 20 cm aside, and no other object at all: nothing hides either finger.
    assert _check([TARGET, Box((0.2, -0.02), (0.12, 0.02), 0.10)]).unseen_share == 0.0
    assert _check([TARGET]).unseen_share == 0.0


def test_the_unseen_veto_is_asked_for_and_says_why() -> None:
    tall = Box((0.0, -0.02), (0.12, 0.02), 0.10)
    vetoed = _check([TARGET, tall], CheckConfig(unseen_veto=True))
    assert vetoed.vetoed is not None and "hides" in vetoed.vetoed
    # A share below the threshold passes.
    assert _check([TARGET, tall], CheckConfig(unseen_veto=True, unseen_veto_share=0.6)).vetoed is None
    assert _check([TARGET], CheckConfig(unseen_veto=True)).vetoed is None


def test_a_low_box_in_front_hides_less_of_the_finger_than_a_tall_one() -> None:
    # 5 cm high: from 30° it hides the space behind it only up to a few cm above the fingertips.
    low = _check([TARGET, Box((0.0, -0.02), (0.12, 0.02), 0.05)]).unseen_share
    tall = _check([TARGET, Box((0.0, -0.02), (0.12, 0.02), 0.10)]).unseen_share
    assert low is not None and tall is not None
    assert 0.0 < low < tall


def test_without_a_gripper_the_unseen_share_is_skipped_and_said() -> None:
    frame, labels = box_scene([TARGET], tilt_deg=TILT_DEG)
    x, y = pixel_of((0.0, 0.05, TARGET.height_m), tilt_deg=TILT_DEG)
    rectangle = np.array([[x, y, math.pi / 2 - 1e-9, 40.0, 10.0]])
    checks = check_grasps(frame, ObjectShape.of(labels == 1), labels > 0, rectangle, None)
    assert checks.checks[0].unseen_share is None
    assert "no gripper" in checks.skipped["unseen_share"]


def test_the_samples_fill_both_fingers_boxes_from_their_tips_up_a_fingers_length() -> None:
    fingers = FingerGeometry(0.06, 0.008, 0.01, 0.025, 0.005, 0.003)
    samples = finger_samples(fingers, 0.075)
    along, across, height = np.abs(samples[:, 0]), samples[:, 1], samples[:, 2]
    assert along.min() == pytest.approx(0.03) and along.max() == pytest.approx(0.04)
    assert (samples[:, 0] > 0).sum() == (samples[:, 0] < 0).sum()
    assert np.abs(across).max() == pytest.approx(0.004)
    assert height.min() == pytest.approx(0.003) and height.max() == pytest.approx(0.075)
    assert samples.shape[0] % (2 * SAMPLES_ACROSS * SAMPLES_ACROSS) == 0


def test_the_unseen_share_turned_off_is_named_as_skipped_and_leaves_the_rest() -> None:
    tall = Box((0.0, -0.02), (0.12, 0.02), 0.10)
    on, off = _check([TARGET, tall]), _check([TARGET, tall], CheckConfig(unseen=False, unseen_veto=True))
    assert off.unseen_share is None and off.vetoed is None  # nothing measured, nothing vetoed for it
    assert (off.width_m, off.finger_volume_clearance_m, off.edge_margin_m) == (
        on.width_m,
        on.finger_volume_clearance_m,
        on.edge_margin_m,
    )
    frame, labels = box_scene([TARGET, tall], tilt_deg=TILT_DEG)
    x, y = pixel_of((0.0, 0.05, TARGET.height_m), tilt_deg=TILT_DEG)
    rectangle = np.array([[x, y, math.pi / 2 - 1e-9, 40.0, 10.0]])
    checks = check_grasps(frame, ObjectShape.of(labels == 1), labels > 0, rectangle, RETHINK, CheckConfig(unseen=False))
    assert "turned off" in checks.skipped["unseen_share"]
