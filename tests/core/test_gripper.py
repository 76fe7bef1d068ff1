from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from typing import Any

import pytest

from app.core.gripper import MAX_OPENING_M, MIN_PLATE_M, Gripper, metres_to_px, px_to_metres
from app.errors import RequestFieldError


@pytest.mark.parametrize("name", sorted(Gripper.PRESETS))
def test_every_preset_builds(name: str) -> None:
    gripper = Gripper.preset(name)
    max_opening, plate, finger_depth, min_opening = Gripper.PRESETS[name]
    assert gripper.name == name
    assert (gripper.max_opening_m, gripper.plate_width_m) == (max_opening, plate)
    assert (gripper.finger_depth_m, gripper.min_opening_m) == (finger_depth, min_opening)
    assert gripper.as_dict()["name"] == name


def test_unknown_preset_lists_the_known_ones() -> None:
    with pytest.raises(RequestFieldError, match="unknown gripper preset 'pr2'") as caught:
        Gripper.preset("pr2")
    for name in Gripper.PRESETS:
        assert name in str(caught.value)


def _invalid(match: str) -> AbstractContextManager[Any]:
    return pytest.raises(RequestFieldError, match=match)


@pytest.mark.parametrize(
    ("kwargs", "outcome"),
    [
        pytest.param({"max_opening_m": 0.08, "plate_width_m": 0.02}, nullcontext(), id="valid"),
        pytest.param(
            {"max_opening_m": 0.079, "plate_width_m": 0.008, "finger_depth_m": 0.075, "min_opening_m": 0.0145},
            nullcontext(),
            id="valid-all-fields",
        ),
        pytest.param({"max_opening_m": MAX_OPENING_M, "plate_width_m": MIN_PLATE_M}, nullcontext(), id="at-bounds"),
        pytest.param({"max_opening_m": math.nan, "plate_width_m": 0.02}, _invalid("finite"), id="nan-opening"),
        pytest.param({"max_opening_m": 0.08, "plate_width_m": math.inf}, _invalid("finite"), id="inf-plate"),
        pytest.param(
            {"max_opening_m": 0.08, "plate_width_m": 0.02, "min_opening_m": math.nan}, _invalid("finite"), id="nan-min"
        ),
        pytest.param(
            {"max_opening_m": 0.08, "plate_width_m": 0.02, "finger_depth_m": -math.inf},
            _invalid("finite"),
            id="inf-finger-depth",
        ),
        pytest.param({"max_opening_m": "0.08", "plate_width_m": 0.02}, _invalid("finite"), id="string"),
        pytest.param({"max_opening_m": -0.08, "plate_width_m": 0.02}, _invalid("max_opening_m"), id="negative"),
        pytest.param({"max_opening_m": 0.0, "plate_width_m": 0.02}, _invalid("max_opening_m"), id="zero"),
        pytest.param({"max_opening_m": 80.0, "plate_width_m": 0.02}, _invalid("max_opening_m"), id="millimetres"),
        pytest.param({"max_opening_m": 0.08, "plate_width_m": 0.0005}, _invalid("plate_width_m"), id="plate-small"),
        pytest.param({"max_opening_m": 0.08, "plate_width_m": 0.6}, _invalid("plate_width_m"), id="plate-large"),
        pytest.param(
            {"max_opening_m": 0.08, "plate_width_m": 0.02, "min_opening_m": 0.08},
            _invalid("min_opening_m"),
            id="min-equals-max",
        ),
        pytest.param(
            {"max_opening_m": 0.08, "plate_width_m": 0.02, "min_opening_m": 0.1},
            _invalid("min_opening_m"),
            id="min-above-max",
        ),
        pytest.param(
            {"max_opening_m": 0.08, "plate_width_m": 0.02, "min_opening_m": -0.01},
            _invalid("min_opening_m"),
            id="min-negative",
        ),
        pytest.param(
            {"max_opening_m": 0.08, "plate_width_m": 0.02, "finger_depth_m": 0.0},
            _invalid("finger_depth_m"),
            id="finger-depth-zero",
        ),
        pytest.param(
            {"max_opening_m": 0.0596, "plate_width_m": 0.008, "finger_thickness_m": 0.0155},
            nullcontext(),
            id="finger-thickness",
        ),
        pytest.param(
            {"max_opening_m": 0.08, "plate_width_m": 0.02, "finger_thickness_m": 15.5},
            _invalid("finger_thickness_m"),
            id="finger-thickness-millimetres",
        ),
        pytest.param(
            {"max_opening_m": 0.08, "plate_width_m": 0.02, "finger_thickness_m": math.nan},
            _invalid("finite"),
            id="finger-thickness-nan",
        ),
    ],
)
def test_gripper_validation(kwargs: dict[str, Any], outcome: AbstractContextManager[Any]) -> None:
    with outcome:
        gripper = Gripper(**kwargs)
        assert gripper.max_opening_m == kwargs["max_opening_m"]


@pytest.mark.parametrize(
    ("length_m", "depth_m", "focal_px", "expected_px"),
    [
        pytest.param(0.05, 1.0, 525.0, 26.25, id="kinect-1m"),
        pytest.param(0.1, 0.5, 525.0, 105.0, id="kinect-half-metre"),
        pytest.param(0.02, 2.0, 600.0, 6.0, id="far"),
        pytest.param(0.0, 0.7, 525.0, 0.0, id="zero-length"),
    ],
)
def test_metres_to_px_and_back(length_m: float, depth_m: float, focal_px: float, expected_px: float) -> None:
    assert metres_to_px(length_m, depth_m, focal_px) == pytest.approx(expected_px, rel=1e-12)
    assert px_to_metres(expected_px, depth_m, focal_px) == pytest.approx(length_m, rel=1e-12)


@pytest.mark.parametrize(("depth_m", "focal_px"), list(itertools.product([0.3, 0.7, 1.0, 2.5], [100.0, 525.0, 1400.0])))
def test_round_trip_over_a_grid(depth_m: float, focal_px: float) -> None:
    lengths_m = [0.001, 0.0145, 0.05, 0.085, 0.3]
    back = [px_to_metres(metres_to_px(length, depth_m, focal_px), depth_m, focal_px) for length in lengths_m]
    assert back == pytest.approx(lengths_m, rel=1e-12)


@pytest.mark.parametrize("convert", [metres_to_px, px_to_metres])
@pytest.mark.parametrize(
    ("depth_m", "focal_px"),
    [
        pytest.param(0.0, 525.0, id="zero-depth"),
        pytest.param(-1.0, 525.0, id="negative-depth"),
        pytest.param(1.0, 0.0, id="zero-focal"),
        pytest.param(1.0, -525.0, id="negative-focal"),
        pytest.param(math.nan, 525.0, id="nan-depth"),
    ],
)
def test_non_positive_depth_or_focal(
    convert: Callable[[float, float, float], float], depth_m: float, focal_px: float
) -> None:
    with pytest.raises(ValueError, match="must be positive"):
        convert(0.05, depth_m, focal_px)
