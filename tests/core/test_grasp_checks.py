"""The geometric checks (app/core/grasp_checks.py) on scenes of known geometry: boxes of known size on a table,
ray-cast without noise (tests/scene_geometry.py), seen from above and obliquely."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from app.core.grasp_checks import ACROSS_OFFSET_LIMIT, CheckConfig, GraspChecker, check_grasps
from app.core.gripper import Gripper, parse_gripper
from app.core.rgbd import RGBDFrame
from app.core.strip_profile import ObjectShape
from tests.scene_geometry import Box, box_scene, pixel_of, px_per_m

RETHINK = Gripper.preset("rethink_electric")


def _rectangle(centre_m, angle_rad: float, opening_m: float, *, top_m: float, tilt_deg: float = 0.0) -> np.ndarray:
    """A rectangle at a world point on a box's top, its opening in metres converted at the top's camera z."""
    x, y = pixel_of((*centre_m, top_m), tilt_deg=tilt_deg)
    scale = px_per_m(0.7 - top_m)
    return np.array([x, y, angle_rad, opening_m * scale, RETHINK.plate_width_m * scale])


def _checks(frame: RGBDFrame, labels: np.ndarray, rectangles: np.ndarray, gripper: Gripper | None = RETHINK):
    return check_grasps(frame, ObjectShape.of(labels == 1), labels > 0, rectangles, gripper)


@pytest.mark.parametrize("width_m", [0.03, 0.05, 0.065])
@pytest.mark.parametrize("tilt_deg", [0.0, 25.0])
def test_a_box_of_known_width_is_measured_within_3_mm(width_m: float, tilt_deg: float) -> None:
    frame, labels = box_scene([Box((0.0, 0.0), (width_m, 0.12), 0.06)], tilt_deg=tilt_deg)
    across = _rectangle((0.0, 0.0), 0.0, 0.075, top_m=0.06, tilt_deg=tilt_deg)
    found = _checks(frame, labels, across[None])
    check = found.checks[0]
    assert check.width_m == pytest.approx(width_m, abs=0.003)
    assert check.vetoed is None and check.clearance_m is not None
    assert check.clearance_m == pytest.approx((RETHINK.max_opening_m - width_m) / 2, abs=0.004)
    assert check.antipodal_deg is not None and check.antipodal_deg < 10  # square on two parallel sides
    assert found.approach == "support_normal"


def test_a_neighbouring_box_in_a_fingers_way_gives_a_negative_clearance_and_a_veto() -> None:
    # The finger opens to 3.95 cm from the centre and is 1 cm thick: a neighbour 4.4 cm out is in its way.
    boxes = [Box((0.0, 0.0), (0.05, 0.12), 0.06), Box((0.059, 0.0), (0.03, 0.12), 0.06)]
    frame, labels = box_scene(boxes)
    check = _checks(frame, labels, _rectangle((0.0, 0.0), 0.0, 0.075, top_m=0.06)[None]).checks[0]
    assert check.clearance_m is not None and check.clearance_m < 0
    assert check.neighbour_clearance_m is not None and check.neighbour_clearance_m < 0
    assert check.vetoed is not None and "neighbouring object" in check.vetoed
    # Along the other axis the neighbour is out of the fingers' way: positive, no veto.
    along = _rectangle((0.0, 0.0), math.pi / 2 - 1e-6, 0.075, top_m=0.06)
    far = box_scene([Box((0.0, 0.0), (0.05, 0.05), 0.06), Box((0.059, 0.0), (0.03, 0.12), 0.06)])
    other = check_grasps(far[0], ObjectShape.of(far[1] == 1), far[1] > 0, along[None], RETHINK).checks[0]
    assert other.vetoed is None and other.clearance_m is not None and other.clearance_m > 0


def test_a_grippers_own_finger_thickness_decides_whether_a_near_neighbour_is_in_its_way() -> None:
    # The fingers open to 3.95 cm from the centre; the neighbour's face is 5.2 cm out: clear of the checks' 1 cm
    # fingers by 2.5 mm, 3 mm inside fingers 1.55 cm thick (the simulated Rethink finger's body).
    boxes = [Box((0.0, 0.0), (0.05, 0.12), 0.06), Box((0.067, 0.0), (0.03, 0.12), 0.06)]
    frame, labels = box_scene(boxes)
    rectangle = _rectangle((0.0, 0.0), 0.0, 0.075, top_m=0.06)[None]
    thin = _checks(frame, labels, rectangle).checks[0]
    thick_gripper = parse_gripper('{"max_opening_m": 0.079, "plate_width_m": 0.008, "finger_thickness_m": 0.0155}')
    assert thick_gripper is not None and thick_gripper.finger_thickness_m == 0.0155
    thick = _checks(frame, labels, rectangle, thick_gripper).checks[0]
    assert thin.vetoed is None and thin.neighbour_clearance_m == pytest.approx(0.0025, abs=0.002)
    assert thick.neighbour_clearance_m == pytest.approx(-0.003, abs=0.002)
    assert thick.finger_volume_clearance_m is not None and thick.finger_volume_clearance_m < 0
    assert thick.vetoed is not None and "neighbouring object" in thick.vetoed


def test_a_neighbour_low_enough_for_the_fingers_to_pass_over_is_no_obstacle() -> None:
    boxes = [Box((0.0, 0.0), (0.05, 0.12), 0.06), Box((0.059, 0.0), (0.03, 0.12), 0.01)]  # 1 cm tall
    frame, labels = box_scene(boxes)
    check = _checks(frame, labels, _rectangle((0.0, 0.0), 0.0, 0.075, top_m=0.06)[None]).checks[0]
    assert check.vetoed is None and check.clearance_m is not None and check.clearance_m > 0


@pytest.mark.parametrize("offset_m", [0.0, 0.02, 0.04])
def test_a_grasp_off_the_centroid_reports_its_offset_in_metres(offset_m: float) -> None:
    frame, labels = box_scene([Box((0.0, 0.0), (0.05, 0.14), 0.06)])
    off = _rectangle((0.0, offset_m), 0.0, 0.075, top_m=0.06)  # across the box, moved along its length
    check = _checks(frame, labels, off[None]).checks[0]
    assert check.centre_offset_m == pytest.approx(offset_m, abs=0.003)


def test_a_grasp_is_recentred_on_the_object_along_its_closing_axis() -> None:
    frame, labels = box_scene([Box((0.0, 0.0), (0.05, 0.12), 0.06)])
    shifted = _rectangle((0.012, 0.0), 0.0, 0.075, top_m=0.06)  # 1.2 cm to the side, along the closing axis
    check = _checks(frame, labels, shifted[None]).checks[0]
    centre = pixel_of((0.0, 0.0, 0.06))
    assert check.recentred[0] == pytest.approx(centre[0], abs=1.5)
    assert check.recentred[1] == pytest.approx(centre[1], abs=1.5)
    assert check.recentred[2:] == pytest.approx(shifted[2:].tolist())


def test_seen_obliquely_a_tall_box_is_recentred_on_its_top_not_down_its_side() -> None:
    """The mask of a tall box seen at an angle holds its side: re-centring along the image's axis put the grasp
    halfway down the side (a simulated cereal box, whose fingers then landed on its edge)."""
    frame, labels = box_scene([Box((0.0, 0.0), (0.06, 0.03), 0.2)], tilt_deg=30.0)
    across = _rectangle((0.0, 0.0), math.pi / 2 - 1e-6, 0.06, top_m=0.2, tilt_deg=30.0)  # across the 3 cm side
    check = _checks(frame, labels, across[None]).checks[0]
    top = pixel_of((0.0, 0.0, 0.2), tilt_deg=30.0)
    assert math.hypot(check.recentred[0] - top[0], check.recentred[1] - top[1]) < 3.0
    assert check.width_m == pytest.approx(0.03, abs=0.003)


@pytest.mark.parametrize(
    ("box", "opening_m", "why"),
    [
        pytest.param(Box((0.0, 0.0), (0.09, 0.12), 0.06), 0.1, "the gripper opens", id="wider-than-the-opening"),
        pytest.param(Box((0.0, 0.0), (0.01, 0.12), 0.02), 0.04, "the gripper closes to", id="thinner-than-it-closes"),
    ],
)
def test_what_the_gripper_cannot_span_is_vetoed(box: Box, opening_m: float, why: str) -> None:
    frame, labels = box_scene([box])
    check = _checks(frame, labels, _rectangle((0.0, 0.0), 0.0, opening_m, top_m=box.height_m)[None]).checks[0]
    assert check.vetoed is not None and why in check.vetoed


def test_a_rectangle_beside_the_object_is_vetoed_with_a_gripper_only() -> None:
    frame, labels = box_scene([Box((0.0, 0.0), (0.05, 0.12), 0.06)])
    beside = _rectangle((0.12, 0.0), 0.0, 0.06, top_m=0.0)
    assert _checks(frame, labels, beside[None]).checks[0].vetoed == "no object between the jaws"
    assert _checks(frame, labels, beside[None], gripper=None).checks[0].vetoed is None


def test_skipped_checks_are_named() -> None:
    frame, labels = box_scene([Box((0.0, 0.0), (0.05, 0.12), 0.06)])
    rectangle = _rectangle((0.0, 0.0), 0.0, 0.075, top_m=0.06)[None]
    no_gripper = _checks(frame, labels, rectangle, gripper=None)
    assert set(no_gripper.skipped) == {
        "clearance_m",
        "neighbour_clearance_m",
        "finger_volume_clearance_m",
        "hand_clearance_m",
        "edge_margin_m",
        "across_offset_fraction",
        "unseen_share",
    }
    assert "no gripper" in no_gripper.skipped["clearance_m"]
    # A gripper that gives no hand sizes (the presets): the hand alone is skipped, and says why.
    with_fingers = _checks(frame, labels, rectangle)
    assert set(with_fingers.skipped) == {"neighbour_clearance_m", "hand_clearance_m"}
    assert "hand sizes" in with_fingers.skipped["hand_clearance_m"]
    assert no_gripper.checks[0].clearance_m is None and no_gripper.checks[0].width_m is not None
    blind = RGBDFrame(rgb=frame.rgb, depth_m=frame.depth_m)  # no intrinsics
    found = check_grasps(blind, ObjectShape.of(labels == 1), labels > 0, rectangle, RETHINK)
    assert found.approach is None
    assert {"clearance_m", "width_m", "centre_offset_m"} <= set(found.skipped)
    assert all("intrinsics" in found.skipped[name] for name in ("clearance_m", "width_m", "centre_offset_m"))
    assert found.skipped["neighbour_clearance_m"] == "one object in the frame"
    check = found.checks[0]
    assert (check.width_m, check.clearance_m, check.centre_offset_m, check.vetoed) == (None, None, None, None)
    assert check.antipodal_deg is not None  # from the mask alone


def test_the_object_top_centre_is_its_top_faces_middle_seen_obliquely() -> None:
    frame, labels = box_scene([Box((0.0, 0.0), (0.06, 0.03), 0.2)], tilt_deg=30.0)
    checker = GraspChecker(frame, ObjectShape.of(labels == 1), labels > 0, RETHINK)
    centre = checker.top_centre_px()
    assert centre is not None
    top = pixel_of((0.0, 0.0, 0.2), tilt_deg=30.0)
    assert math.hypot(centre[0] - top[0], centre[1] - top[1]) < 3.0
    mask_centroid = ObjectShape.of(labels == 1).centroid  # the mask's own lies down the box's side
    assert math.hypot(mask_centroid[0] - top[0], mask_centroid[1] - top[1]) > 10.0


@pytest.mark.parametrize("tilt_deg", [0.0, 25.0])
def test_the_plates_margin_inside_the_objects_edge_is_measured_in_metres(tilt_deg: float) -> None:
    """A 5 × 12 cm box closed across its width at several points along it: the margin is how far the plates'
    nearer side (4 mm from the centre line) is from the box's end, negative once a plate hangs over it."""
    frame, labels = box_scene([Box((0.0, 0.0), (0.05, 0.12), 0.06)], tilt_deg=tilt_deg)
    along_m = np.array([0.0, 0.03, 0.05, 0.058])
    rectangles = np.array([_rectangle((0.0, y), 0.0, 0.075, top_m=0.06, tilt_deg=tilt_deg) for y in along_m])
    margins = np.array([c.edge_margin_m for c in _checks(frame, labels, rectangles).checks], dtype=float)
    half_plate = RETHINK.plate_width_m / 2
    assert margins[0] == pytest.approx(0.05 - half_plate, abs=0.003)  # the reach caps it at 5 cm from the line
    np.testing.assert_allclose(margins[1:3], 0.06 - along_m[1:3] - half_plate, atol=0.003)
    assert margins[3] < 0  # the plate's side is 2 mm past the box's end
    assert np.all(np.diff(margins) < 0)
    without = _checks(frame, labels, rectangles, gripper=None)
    assert all(c.edge_margin_m is None for c in without.checks) and "edge_margin_m" in without.skipped


def test_the_edge_margin_turned_off_is_named_as_skipped_and_leaves_the_rest() -> None:
    frame, labels = box_scene([Box((0.0, 0.0), (0.05, 0.12), 0.06)])
    rectangle = _rectangle((0.0, 0.03), 0.0, 0.075, top_m=0.06)[None]
    on = _checks(frame, labels, rectangle)
    off = check_grasps(
        frame, ObjectShape.of(labels == 1), labels > 0, rectangle, RETHINK, CheckConfig(edge_margin=False)
    )
    assert on.checks[0].edge_margin_m is not None and off.checks[0].edge_margin_m is None
    assert "turned off" in off.skipped["edge_margin_m"] and "edge_margin_m" not in on.skipped
    assert off.checks[0].across_offset_fraction is None and "turned off" in off.skipped["across_offset_fraction"]
    same = {"edge_margin_m": on.checks[0].edge_margin_m, "across_offset_fraction": on.checks[0].across_offset_fraction}
    assert dataclasses.replace(off.checks[0], **same) == on.checks[0]


@pytest.mark.parametrize("tilt_deg", [0.0, 25.0])
def test_how_far_from_the_objects_middle_across_the_closing_axis_a_grasp_closes(tilt_deg: float) -> None:
    """A 5 × 12 cm box closed across its width at points along it: the fraction is the offset from the middle of
    the extent over its half, the extent capped at 5 cm each side of the line (so 0.25 at 3 cm along, 0.8 at 5.5 cm,
    5 mm from the end); the veto (on by default) acts past its limit."""
    frame, labels = box_scene([Box((0.0, 0.0), (0.05, 0.12), 0.06)], tilt_deg=tilt_deg)
    along_m = np.array([0.0, 0.015, 0.03, 0.055])
    rectangles = np.array([_rectangle((0.0, y), 0.0, 0.075, top_m=0.06, tilt_deg=tilt_deg) for y in along_m])
    checks = _checks(frame, labels, rectangles).checks
    fractions = np.array([c.across_offset_fraction for c in checks], dtype=float)
    # The extent runs to the box's end on one side and to the reach's 5 cm on the other.
    high, low = np.minimum(0.06 - along_m, 0.05), np.minimum(0.06 + along_m, 0.05)
    expected = np.abs(high - low) / (high + low)
    np.testing.assert_allclose(fractions, expected, atol=0.08)
    assert fractions[0] < 0.1 and fractions[-1] > 0.75 and np.all(np.diff(fractions) > 0)
    # The default veto: past sin 43.5° (the last, 5 mm from the box's end); a limit of 0.2 takes the third too.
    assert [c.vetoed is not None for c in checks] == list(fractions > ACROSS_OFFSET_LIMIT) == [False] * 3 + [True]
    assert "from the object's middle to its end" in str(checks[-1].vetoed)
    shape = ObjectShape.of(labels == 1)
    for config, expected in (
        (CheckConfig(across_offset_limit=0.2), fractions > 0.2),
        (CheckConfig(across_offset_veto=False), [False] * 4),
    ):
        answered = check_grasps(frame, shape, labels > 0, rectangles, RETHINK, config).checks
        assert [c.vetoed is not None for c in answered] == list(expected)
    without = _checks(frame, labels, rectangles, gripper=None)
    assert all(c.across_offset_fraction is None for c in without.checks)
    assert "across_offset_fraction" in without.skipped


def test_the_across_offset_limit_is_a_fraction() -> None:
    with pytest.raises(ValueError, match="across_offset_limit"):
        CheckConfig(across_offset_limit=1.5)


def test_the_friction_cone_veto_is_off_by_default_and_vetoes_contacts_outside_the_cone() -> None:
    """``CheckConfig.friction_cone_veto``: a grasp across a narrow box 55° askew has its contacts' normals outside
    the friction cone (atan 0.95 ≈ 43.5°): reported either way, vetoed only when asked; a square grasp never is."""
    from app.core.grasp_checks import FRICTION_CONE_DEG

    frame, labels = box_scene([Box((0.0, 0.0), (0.02, 0.12), 0.06)])  # 3.5 cm along the askew axis: it fits
    rectangles = np.stack(
        [_rectangle((0.0, 0.0), math.radians(55.0), 0.075, top_m=0.06), _rectangle((0.0, 0.0), 0.0, 0.075, top_m=0.06)]
    )
    shape, objects = ObjectShape.of(labels == 1), labels > 0
    plain = check_grasps(frame, shape, objects, rectangles, RETHINK).checks
    vetoing = check_grasps(frame, shape, objects, rectangles, RETHINK, CheckConfig(friction_cone_veto=True)).checks
    assert pytest.approx(43.53, abs=0.01) == FRICTION_CONE_DEG and CheckConfig().friction_cone_veto is False
    askew, square = vetoing
    assert plain[0].antipodal_deg is not None and plain[0].antipodal_deg > FRICTION_CONE_DEG
    assert plain[0].vetoed is None and askew.vetoed is not None and "friction cone" in askew.vetoed
    assert square.vetoed is None and plain[1].vetoed is None
    with pytest.raises(ValueError, match="friction_cone_deg"):
        CheckConfig(friction_cone_deg=90.0)


#: The simulated Baxter's gripper with its hand (robosuite's gripper base: 10.4 cm along the closing axis with the
#: fingers' roots, 6.6 cm across, its lowest point 5.4 cm above the fingertips), as the robot client sends it.
HANDED = parse_gripper(
    '{"max_opening_m": 0.0596, "plate_width_m": 0.008, "finger_depth_m": 0.075, "min_opening_m": 0.0134, '
    '"hand_length_m": 0.104, "hand_width_m": 0.066, "hand_above_tips_m": 0.054}'
)


@pytest.mark.parametrize(
    ("neighbour_height_m", "hits"),
    [pytest.param(0.14, True, id="a-tall-neighbour-under-the-hand"), pytest.param(0.07, False, id="a-low-one")],
)
def test_a_tall_neighbour_under_the_hand_gives_a_negative_hand_clearance_and_the_veto_when_asked(
    neighbour_height_m: float, hits: bool
) -> None:
    """A 4 cm box 6 cm tall; a neighbour 4.6 cm from its centre along the closing axis: clear of the open fingers
    (their outer sides 3.98 cm out, 5 mm short of it), under the hand (5.2 cm out). The hand comes down to 5.4 cm
    above the fingertips, which are 2.5 cm below the box's top: 8.9 cm above the table. A neighbour 14 cm tall
    stands 5.1 cm into it; one 7 cm tall stays 1.9 cm below it."""
    boxes = [Box((0.0, 0.0), (0.04, 0.12), 0.06), Box((0.056, 0.0), (0.02, 0.12), neighbour_height_m)]
    frame, labels = box_scene(boxes)
    rectangle = _rectangle((0.0, 0.0), 0.0, 0.055, top_m=0.06)[None]
    assert HANDED is not None and HANDED.has_hand
    plain = _checks(frame, labels, rectangle, HANDED).checks[0]
    vetoing = check_grasps(
        frame, ObjectShape.of(labels == 1), labels > 0, rectangle, HANDED, CheckConfig(hand_veto=True)
    )
    assert plain.finger_volume_clearance_m is not None and plain.finger_volume_clearance_m > 0
    assert plain.vetoed is None and plain.hand_clearance_m is not None
    assert plain.hand_clearance_m == pytest.approx(0.089 - neighbour_height_m, abs=0.005)
    if hits:
        assert vetoing.checks[0].vetoed is not None and "hand" in vetoing.checks[0].vetoed
    else:
        assert vetoing.checks[0].vetoed is None


def test_a_gripper_gives_all_three_hand_sizes_or_none() -> None:
    from app.errors import GripperError

    with pytest.raises(GripperError, match="hand needs all of"):
        parse_gripper('{"max_opening_m": 0.06, "plate_width_m": 0.008, "hand_length_m": 0.1}')
    assert not Gripper.preset("rethink_electric").has_hand
