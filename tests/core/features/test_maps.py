from __future__ import annotations

import contextlib

import numpy as np
import pytest

from app.core.features.cloud_cues import MISSING_BIN
from app.core.features.maps import N_CHANNELS, N_IMAGE_CHANNELS, Region, channel_names, frame_maps
from app.core.rgbd import RGBDFrame
from tests.factories import make_scene


def test_channel_names() -> None:
    names = channel_names()
    assert len(names) == N_CHANNELS == 20
    assert names[:2] == ["colour.Cb", "colour.Cr"]
    assert names[N_IMAGE_CHANNELS:] == ["depth", "normal", "curvature"]


@pytest.mark.parametrize(
    "region",
    [
        pytest.param(Region(200, 150, 420, 330), id="interior"),
        pytest.param(Region(0, 0, 120, 90), id="top-left-corner"),
        pytest.param(Region(560, 400, 640, 480), id="bottom-right-corner"),
    ],
)
def test_region_maps_equal_the_whole_frame_maps_there(region: Region) -> None:
    frame = make_scene(seed=3).sample.frame
    whole = frame_maps(frame)
    part = frame_maps(frame, region)
    np.testing.assert_array_equal(part.bins, region.cut(whole.bins.transpose(1, 2, 0)).transpose(2, 0, 1))
    np.testing.assert_array_equal(part.points_m, region.cut(whole.points_m))
    np.testing.assert_allclose(part.surface.normals, region.cut(whole.surface.normals), atol=1e-6)


def test_rgb_only_frame_has_missing_cloud_channels() -> None:
    rgb = make_scene(seed=4, small=True).sample.frame.rgb
    maps = frame_maps(RGBDFrame(rgb=rgb))
    assert (maps.bins[N_IMAGE_CHANNELS:] == MISSING_BIN).all()
    assert (maps.bins[:N_IMAGE_CHANNELS] < 15).all()
    assert maps.points_m is None and maps.surface is None


def test_depth_without_intrinsics_gives_the_depth_cue_only() -> None:
    frame = make_scene(seed=4, small=True).sample.frame
    maps = frame_maps(RGBDFrame(rgb=frame.rgb, depth_m=frame.depth_m))
    assert (maps.bins[N_IMAGE_CHANNELS] != MISSING_BIN).any()
    assert (maps.bins[N_IMAGE_CHANNELS + 1 :] == MISSING_BIN).all()
    assert maps.points_m is None


@pytest.mark.parametrize(
    ("points", "expected", "raises"),
    [
        ([[10.2, 20.7], [30.1, 25.0]], Region(8, 18, 34, 28), contextlib.nullcontext()),
        ([[-5.0, -5.0], [700.0, 500.0]], Region(0, 0, 640, 480), contextlib.nullcontext()),
    ],
)
def test_region_around_points(points: list, expected: Region, raises: contextlib.AbstractContextManager) -> None:
    with raises:
        assert Region.around(np.array(points), (480, 640), margin_px=2) == expected


def test_empty_region_is_refused() -> None:
    with pytest.raises(ValueError, match="empty region"):
        Region(10, 10, 10, 20)
