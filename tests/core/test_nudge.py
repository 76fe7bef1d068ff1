from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.detector import DetectorConfig
from app.core.features.maps import Region
from app.core.nudge import NUDGES_PER_CANDIDATE, NudgeConfig, inside, keep_better, nudges


def test_nudges_move_one_coordinate_at_a_time() -> None:
    parent = np.array([[100.0, 50.0, 0.0, 40.0, 10.0]])
    moved, parents = nudges(parent, NudgeConfig(top=1), openings_px=(10.0, 100.0))
    assert moved.shape == (NUDGES_PER_CANDIDATE, 5)
    assert parents.tolist() == [0] * NUDGES_PER_CANDIDATE
    expected = [
        [108.0, 50.0, 0.0, 40.0, 10.0],  # along the closing axis: ± 0.2 × opening
        [92.0, 50.0, 0.0, 40.0, 10.0],
        [100.0, 55.0, 0.0, 40.0, 10.0],  # across it: ± 0.5 × jaw
        [100.0, 45.0, 0.0, 40.0, 10.0],
        [100.0, 50.0, math.radians(10), 40.0, 10.0],  # turned ± 10°
        [100.0, 50.0, -math.radians(10), 40.0, 10.0],
        [100.0, 50.0, 0.0, 50.0, 10.0],  # opening × / ÷ 1.25
        [100.0, 50.0, 0.0, 32.0, 10.0],
    ]
    np.testing.assert_allclose(moved, expected, atol=1e-9)


def test_nudges_follow_the_closing_axis_and_keep_angles_in_range() -> None:
    parent = np.array([[0.0, 0.0, math.radians(85), 20.0, 8.0]])
    moved, _ = nudges(parent, NudgeConfig(top=1), openings_px=(10.0, 100.0))
    # Along a closing axis at 85°: mostly down the image.
    np.testing.assert_allclose(moved[0, :2], 4.0 * np.array([math.cos(math.radians(85)), math.sin(math.radians(85))]))
    # 85° + 10° is the same undirected axis as −85°.
    assert moved[4, 2] == pytest.approx(math.radians(-85))
    assert np.all((moved[:, 2] >= -math.pi / 2) & (moved[:, 2] < math.pi / 2))


def test_nudged_openings_stay_within_the_searched_ones() -> None:
    params = np.array([[0.0, 0.0, 0.0, 30.0, 8.0], [0.0, 0.0, 0.0, 12.0, 8.0]])
    moved, parents = nudges(params, NudgeConfig(top=2), openings_px=(12.0, 33.0))
    openings = moved[:, 3]
    assert openings.min() >= 12.0 and openings.max() <= 33.0
    # The first rectangle widens to the limit; the second cannot narrow, so that nudge is dropped.
    assert 33.0 in openings[parents == 0]
    assert (parents == 1).sum() == NUDGES_PER_CANDIDATE - 1


def test_inside_checks_every_corner() -> None:
    region = Region(0, 0, 100, 50)
    params = np.array(
        [
            [50.0, 25.0, 0.0, 20.0, 10.0],  # well inside
            [95.0, 25.0, 0.0, 20.0, 10.0],  # reaches past x1
            [50.0, 25.0, math.pi / 2 - 0.01, 60.0, 10.0],  # stood upright, taller than the region
        ]
    )
    assert inside(params, region).tolist() == [True, False, False]
    assert inside(np.zeros((0, 5)), region).shape == (0,)


def test_keep_better_takes_only_strict_improvements() -> None:
    score = np.array([0.5, 0.7, 0.2])
    nudge_score = np.array([0.4, 0.6, 0.55, 0.7, 0.7])
    parents = np.array([0, 0, 0, 1, 1])
    assert keep_better(score, nudge_score, parents) == {0: 1}


@pytest.mark.parametrize(
    "kwargs", [{"top": -1}, {"shift_along": -0.1}, {"shift_across": -1.0}, {"turn_deg": -5.0}, {"opening_factor": 0.9}]
)
def test_nudge_config_is_validated(kwargs: dict) -> None:
    with pytest.raises(ValueError, match="nudge"):
        NudgeConfig(**kwargs)


def test_the_detector_config_says_when_it_nudges() -> None:
    assert "nudged" not in DetectorConfig().describe()
    assert "the best 3 nudged" in DetectorConfig(nudge=NudgeConfig(top=3)).describe()
