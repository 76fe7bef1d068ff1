from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.features.cloud_cues import MISSING_BIN
from app.core.features.maps import Region, frame_maps
from app.core.features.orientation import rectangle_channels
from app.core.features.search_maps import (
    angle_score_maps,
    rotated_integrals,
    rotation_to_map,
    score_components,
)
from tests.factories import make_scene


@pytest.fixture(scope="module")
def maps():
    return frame_maps(make_scene(seed=21).sample.frame, Region(250, 180, 390, 300))


@pytest.fixture(scope="module")
def weights() -> np.ndarray:
    return np.random.default_rng(0).normal(size=(20, 3, 15)).astype(np.float32)


def _brute_force(maps, weights: np.ndarray, angle_rad: float) -> np.ndarray:
    """Σ_c W[c, s, bin of the image channel c reads], missing → 0, pixel by pixel."""
    channels = rectangle_channels(angle_rad)[0]
    out = np.zeros((3, *maps.region.shape))
    for c in range(20):
        bins = maps.bins[channels[c]]
        known = bins != MISSING_BIN
        for s in range(3):
            out[s][known] += weights[c, s, bins[known]]
    return out


@pytest.mark.parametrize("angle_deg", [90, 0, 20, 40, 60, 80, -20, -40, -60, -80, 45, 15])
def test_angle_score_maps_equal_the_per_pixel_sum(maps, weights: np.ndarray, angle_deg: float) -> None:
    components = score_components(maps, weights)
    angle = math.radians(angle_deg)
    np.testing.assert_allclose(angle_score_maps(components, angle), _brute_force(maps, weights, angle), atol=1e-4)


@pytest.mark.parametrize("angle_deg", [0, 40, -75])
def test_a_coarser_grid_averages_blocks(maps, weights: np.ndarray, angle_deg: float) -> None:
    components = score_components(maps, weights, step_px=2)
    angle = math.radians(angle_deg)
    h, w = (n // 2 for n in maps.region.shape)
    assert components.shape == (h, w)
    fine = _brute_force(maps, weights, angle)[:, : 2 * h, : 2 * w]
    expected = fine.reshape(3, h, 2, w, 2).mean(axis=(2, 4))
    np.testing.assert_allclose(angle_score_maps(components, angle), expected, atol=1e-4)


def test_weights_shape_and_step_are_checked(maps) -> None:
    with pytest.raises(ValueError, match="weights must be"):
        score_components(maps, np.zeros((17, 3, 15)))
    with pytest.raises(ValueError, match="step_px"):
        score_components(maps, np.zeros((20, 3, 15)), step_px=0)


@pytest.mark.parametrize("step_px", [1, 2])
@pytest.mark.parametrize("angle_deg", [90.0, 0.0, -90.0 + 1e-9])
def test_strip_sums_from_the_integrals_at_quarter_turns(
    maps, weights: np.ndarray, angle_deg: float, step_px: int
) -> None:
    """At quarter turns the rotation maps pixel centres onto pixel centres, so a strip sum read from the
    integral images equals the sum over the same pixels of the score map; ``to_image`` places each rotated pixel
    at the centre of the image block its map pixel stands for."""
    components = score_components(maps, weights, step_px=step_px)
    angle = math.radians(angle_deg)
    rotated = rotated_integrals(components, angle)
    # The rotated frame's +y′ is the closing direction, +x′ the jaw direction (sin a, −cos a).
    axes = [[math.sin(angle), math.cos(angle)], [-math.cos(angle), math.sin(angle)]]
    np.testing.assert_allclose(rotated.to_map[:, :2], axes)
    half = (step_px - 1) / 2
    np.testing.assert_allclose(rotated.to_image[:, :2], step_px * np.array(axes))
    np.testing.assert_allclose(
        rotated.to_image[:, 2], step_px * rotated.to_map[:, 2] + [maps.region.x0 + half, maps.region.y0 + half]
    )
    scores = angle_score_maps(components, angle)
    x0, y0, width, height = 13, 21, 24, 30  # a block in the rotated frame
    ii = rotated.integrals
    block = ii[y0 + height, x0 + width] - ii[y0, x0 + width] - ii[y0 + height, x0] + ii[y0, x0]
    xs, ys = np.meshgrid(np.arange(x0, x0 + width), np.arange(y0, y0 + height))
    map_xy = rotated.to_map @ np.stack([xs.ravel(), ys.ravel(), np.ones(xs.size)])
    cols, rows = np.rint(map_xy[0]).astype(int), np.rint(map_xy[1]).astype(int)
    np.testing.assert_allclose(block[:3], scores[:, rows, cols].sum(axis=1), rtol=1e-4, atol=1e-3)
    assert block[3] == pytest.approx(width * height)  # the block lies wholly inside the region
    # A mask turned the same way reads the same pixels.
    marker = np.zeros(components.shape, np.uint8)
    marker[rows[0], cols[0]] = 1
    assert rotated.warp(marker, nearest=True)[y0, x0] == 1


@pytest.mark.parametrize("angle_deg", [0.0, 33.0, 90.0, -71.0])
def test_rotation_holds_the_whole_region(angle_deg: float) -> None:
    region = Region(10, 20, 150, 100)
    affine, (width, height) = rotation_to_map(region.shape, math.radians(angle_deg))
    corners = np.array([[0, 0, 1], [width - 1, 0, 1], [0, height - 1, 1], [width - 1, height - 1, 1]]).T
    image = affine @ corners
    h, w = region.shape
    # The rotated canvas's corners lie outside (or on) the region's pixel box, so the region fits inside it.
    assert image[0].min() <= 0.5 and image[0].max() >= w - 1.5
    assert image[1].min() <= 0.5 and image[1].max() >= h - 1.5
    assert width * height <= (w + h) ** 2
