from __future__ import annotations

import numpy as np
import pytest

from app.core.features.maps import channel_names
from app.core.features.orientation import edge_shift, quarter_turned, rectangle_channels

NAMES = channel_names()


@pytest.mark.parametrize(
    ("angle_deg", "rect_channel", "image_channel"),
    [
        (90, "edge.000", "edge.000"),  # closing vertical: the rectangle frame is the image frame
        (90, "texture.L3E3", "texture.L3E3"),
        (0, "edge.000", "edge.090"),  # closing horizontal: the jaws meet vertical image edges
        (0, "texture.L3E3", "texture.E3L3"),
        (0, "texture.E3E3", "texture.E3E3"),
        (60, "edge.000", "edge.150"),
        (60, "edge.030", "edge.000"),
        (-30, "edge.000", "edge.060"),
        (-30, "texture.S3L3", "texture.L3S3"),
        (-60, "colour.Cr", "colour.Cr"),
        (-60, "curvature", "curvature"),
    ],
)
def test_rectangle_channel_reads(angle_deg: float, rect_channel: str, image_channel: str) -> None:
    channels = rectangle_channels(np.radians(angle_deg))[0]
    assert NAMES[channels[NAMES.index(rect_channel)]] == image_channel


def test_each_angle_reads_a_permutation_of_the_channels() -> None:
    for channels in rectangle_channels(np.radians(np.arange(-90, 90, 7.5))):
        assert sorted(channels) == list(range(len(NAMES)))


def test_shift_and_turn_are_consistent_a_quarter_turn_apart() -> None:
    angles = np.radians(np.arange(-89.0, 90.0, 3.7))
    np.testing.assert_array_equal((edge_shift(angles) - 3) % 6, edge_shift(angles - np.pi / 2))
    np.testing.assert_array_equal(quarter_turned(angles), ~quarter_turned(angles - np.pi / 2))
