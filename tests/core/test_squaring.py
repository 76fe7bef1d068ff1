"""Squaring a grasp to the object's outline (app/core/squaring.py), on scenes of known geometry: a box gripped askew
is turned square onto its sides, a chord of a cylinder is moved onto its diameter, and a variant that a check vetoes,
or that is no squarer, never replaces its parent."""

from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest

from app.core.grasp_checks import GraspChecker
from app.core.gripper import Gripper, parse_gripper
from app.core.rectangles import angle_difference
from app.core.squaring import STEP_FRACTIONS, best_variants, squared_checks, squared_variants
from app.core.strip_profile import ObjectShape
from tests.scene_geometry import Box, Cylinder, box_scene, pixel_of, px_per_m

RETHINK = Gripper.preset("rethink_electric")


def _checker(boxes, gripper: Gripper | None = RETHINK, tilt_deg: float = 0.0) -> GraspChecker:
    frame, labels = box_scene(boxes, tilt_deg=tilt_deg)
    return GraspChecker(frame, ObjectShape.of(labels == 1), labels > 0, gripper)


def _rectangle(centre_m, angle_rad: float, *, top_m: float, opening_m: float = 0.075, tilt_deg: float = 0.0):
    x, y = pixel_of((*centre_m, top_m), tilt_deg=tilt_deg)
    scale = px_per_m(0.7 - top_m)
    return np.array([x, y, angle_rad, opening_m * scale, RETHINK.plate_width_m * scale])


def _squared(checker: GraspChecker, rectangle: np.ndarray):
    parent = checker.check(rectangle[None]).checks[0]
    return parent, squared_checks(checker, [0], {0: parent})[0]


@pytest.mark.parametrize("askew_deg", [20.0, -15.0, 35.0])
@pytest.mark.parametrize("tilt_deg", [0.0, 25.0])
def test_a_box_gripped_askew_is_turned_square_onto_its_sides(askew_deg: float, tilt_deg: float) -> None:
    checker = _checker([Box((0.0, 0.0), (0.04, 0.12), 0.06)], tilt_deg=tilt_deg)
    askew = _rectangle((0.0, 0.0), math.radians(askew_deg), top_m=0.06, tilt_deg=tilt_deg)
    parent, squared = _squared(checker, askew)
    assert parent.antipodal_deg is not None and parent.antipodal_deg > abs(askew_deg) - 5
    assert squared.squared_turn_deg is not None and squared.vetoed is None
    assert squared.squared_turn_deg == pytest.approx(-askew_deg, abs=3.0)
    assert abs(math.degrees(angle_difference(squared.recentred[2], 0.0))) < 3.0  # the box's sides face x
    assert squared.antipodal_deg is not None and squared.antipodal_deg < 5.0
    assert squared.width_m == pytest.approx(0.04, abs=0.003)  # across the box, no longer along a diagonal


def test_a_chord_of_a_cylinder_is_moved_onto_its_diameter() -> None:
    checker = _checker([Cylinder((0.0, 0.0), 0.02, 0.08)])
    chord = _rectangle((0.0, 0.011), 0.0, top_m=0.08)
    parent, squared = _squared(checker, chord)
    assert parent.antipodal_deg is not None and parent.antipodal_deg > 25  # asin(1.1 / 2) = 33°
    assert squared.squared_shift_px is not None and squared.vetoed is None
    centre_x, centre_y = pixel_of((0.0, 0.0, 0.08))
    moved_m = math.hypot(squared.recentred[0] - centre_x, squared.recentred[1] - centre_y) / px_per_m(0.62)
    assert moved_m < 0.003
    assert squared.antipodal_deg is not None and squared.antipodal_deg < 12
    assert squared.width_m == pytest.approx(0.04, abs=0.003)


@pytest.mark.parametrize(
    ("gripper", "expectation"),
    [
        pytest.param(RETHINK, contextlib.nullcontext(), id="the-diameter-fits"),
        pytest.param(
            parse_gripper('{"max_opening_m": 0.044, "plate_width_m": 0.008}'),
            pytest.raises(AssertionError),
            id="the-diameter-is-too-wide",
        ),
    ],
)
def test_a_variant_that_a_check_vetoes_never_replaces_its_parent(gripper, expectation) -> None:
    # A 4 cm cylinder: the pads' band on a chord 1.1 cm off its axis measures 3.8 cm, within a gripper that opens
    # 4.4 cm less its margins (3.8 cm) only just; the diameter and the half-way chord (the band then reaches the
    # axis: 4.0 cm) are not.
    checker = _checker([Cylinder((0.0, 0.0), 0.02, 0.08)], gripper=gripper)
    parent, squared = _squared(checker, _rectangle((0.0, 0.011), 0.0, top_m=0.08, opening_m=0.04))
    assert parent.vetoed is None
    with expectation:
        assert squared is not parent and squared.squared_shift_px is not None
    assert squared.vetoed is None


def test_a_grasp_already_square_keeps_its_place() -> None:
    checker = _checker([Box((0.0, 0.0), (0.04, 0.12), 0.06)])
    parent, squared = _squared(checker, _rectangle((0.0, 0.0), 0.0, top_m=0.06))
    assert squared is parent and squared.squared_turn_deg is None


def test_the_variants_are_the_whole_step_and_its_fractions_of_each_candidate_to_move() -> None:
    checker = _checker([Box((0.0, 0.0), (0.04, 0.12), 0.06)])
    rows = np.stack([_rectangle((0.0, 0.0), 0.0, top_m=0.06), _rectangle((0.0, 0.0), 0.4, top_m=0.06)])
    variants = squared_variants(checker.profiles(rows))
    assert variants.parents.tolist() == [1] * len(STEP_FRACTIONS)  # the square one has none
    assert variants.turn_rad[1] == pytest.approx(variants.turn_rad[0] * STEP_FRACTIONS[1] / STEP_FRACTIONS[0])


@pytest.mark.parametrize(
    ("parents_deg", "variants_deg", "executable", "chosen"),
    [
        pytest.param([30.0], [5.0, 12.0], [True, True], {0: 0}, id="the-squarest-wins"),
        pytest.param([30.0], [5.0, 12.0], [False, True], {0: 1}, id="a-vetoed-variant-never"),
        pytest.param([30.0], [31.0, 30.0], [True, True], {}, id="no-squarer-than-its-parent"),
        pytest.param([30.0], [8.0, 8.0], [True, True], {0: 0}, id="a-tie-to-the-whole-step"),
        pytest.param([None], [5.0, 5.0], [True, True], {}, id="a-parent-without-an-angle"),
        pytest.param([30.0], [None, 20.0], [True, True], {0: 1}, id="a-variant-without-an-angle-never"),
    ],
)
def test_best_variants(parents_deg, variants_deg, executable, chosen) -> None:
    assert best_variants(parents_deg, variants_deg, executable, np.array([0, 0])) == chosen
