from __future__ import annotations

import contextlib

import numpy as np
import pytest

from app.core.features.cloud_cues import (
    MISSING_BIN,
    RELIEF_WINDOW_PX,
    bin_values,
    cloud_cues,
    relief_map,
)
from app.core.features.surface import surface_maps
from app.core.rgbd import backproject
from tests.factories import KINECT


def _tilted_table(shape: tuple[int, int] = (200, 240)) -> np.ndarray:
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]]
    return (0.8 + 0.0012 * rows + 0.0004 * cols).astype(np.float32)


def test_relief_of_a_tilted_table_is_zero_away_from_the_border() -> None:
    relief = relief_map(_tilted_table())
    inner = relief[RELIEF_WINDOW_PX:-RELIEF_WINDOW_PX, RELIEF_WINDOW_PX:-RELIEF_WINDOW_PX]
    assert np.abs(inner).max() < 1e-6


def test_an_object_stands_out_from_the_tilted_table() -> None:
    depth = _tilted_table()
    depth[90:110, 110:130] -= 0.03  # a 3 cm box, 20x20 px, well inside the 61x61 window
    relief = relief_map(depth)
    area_share = (20 * 20) / RELIEF_WINDOW_PX**2
    assert relief[100, 120] == pytest.approx(0.03 * (1 - area_share), abs=1e-4)
    assert relief[100, 62] == pytest.approx(0.0, abs=1e-6)  # its window reaches neither the box nor a border


def test_missing_depth_stays_missing_and_is_left_out_of_the_mean() -> None:
    depth = _tilted_table()
    depth[50:60, 50:60] = np.nan
    relief = relief_map(depth)
    assert np.isnan(relief[55, 55])
    assert np.isfinite(relief[~np.isnan(depth)]).all()
    assert abs(relief[55, 70]) < 1e-3


@pytest.mark.parametrize(
    ("values", "expected", "raises"),
    [
        ([0.0, 0.5, 0.999, 1.0], [0, 7, 14, 14], contextlib.nullcontext()),
        ([-3.0, 7.0], [0, 14], contextlib.nullcontext()),
        ([np.nan, np.inf], [MISSING_BIN, MISSING_BIN], contextlib.nullcontext()),
    ],
)
def test_bin_values(values: list[float], expected: list[int], raises: contextlib.AbstractContextManager) -> None:
    with raises:
        np.testing.assert_array_equal(bin_values(np.array(values), 0.0, 1.0), expected)


def test_flat_table_facing_the_camera_has_normal_and_curvature_in_bin_zero() -> None:
    depth = np.full((60, 80), 0.7, dtype=np.float32)
    cues = cloud_cues(relief_map(depth), surface_maps(backproject(depth, KINECT)))
    assert cues.bins.shape == (3, 60, 80)
    assert (cues.bins[1:] == 0).all()


def test_without_a_cloud_only_the_depth_cue_is_known() -> None:
    cues = cloud_cues(relief_map(_tilted_table((40, 50))), None)
    assert (cues.bins[1:] == MISSING_BIN).all()
    assert (cues.bins[0] != MISSING_BIN).all()
    assert cues.surface is None
