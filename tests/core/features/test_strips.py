from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from app.core.features.cloud_cues import MISSING_BIN
from app.core.features.maps import Region, frame_maps
from app.core.features.strips import (
    RATIO_EPSILON,
    SAMPLES_ALONG_CLOSING,
    SAMPLES_ALONG_JAW,
    ratio_features,
    sample_points_xy,
    strip_histograms,
    strip_samples,
)
from app.core.rectangles import GraspRectangle
from app.core.rgbd import RGBDFrame
from tests.factories import make_scene

N_SAMPLES = SAMPLES_ALONG_CLOSING * SAMPLES_ALONG_JAW


def _params(*rects: GraspRectangle) -> np.ndarray:
    return np.array([r.as_array() for r in rects])


def test_samples_lie_inside_the_rectangle_with_top_towards_minus_closing() -> None:
    rect = GraspRectangle(x=50.3, y=40.1, angle=math.radians(35), opening_px=42.0, jaw_px=18.0)
    points, strip = sample_points_xy(_params(rect))
    assert points.shape == (1, N_SAMPLES, 2)
    assert np.bincount(strip).tolist() == [N_SAMPLES // 3] * 3
    polygon = rect.polygon()
    assert shapely.contains_xy(polygon, points[0, :, 0], points[0, :, 1]).all()
    closing = np.array([math.cos(rect.angle), math.sin(rect.angle)])
    along = (points[0] - [rect.x, rect.y]) @ closing
    assert along[strip == 0].max() < -rect.opening_px / 6 < along[strip == 1].min()
    assert along[strip == 1].max() < rect.opening_px / 6 < along[strip == 2].min()


def test_histograms_sum_to_one_inside_and_to_zero_outside_the_maps() -> None:
    frame = make_scene(seed=1, small=True).sample.frame
    maps = frame_maps(frame)
    inside = GraspRectangle(x=80.0, y=60.0, angle=0.3, opening_px=30.0, jaw_px=12.0)
    outside = GraspRectangle(x=-100.0, y=-100.0, angle=0.3, opening_px=30.0, jaw_px=12.0)
    params = _params(inside, outside)
    hist = strip_histograms(maps, params, strip_samples(params, maps.region))
    assert hist.shape == (2, 20, 3, 15)
    np.testing.assert_allclose(hist[0].sum(axis=-1), 1.0, atol=1e-6)
    assert (hist[1] == 0).all()


def test_uniform_colour_patch_puts_all_mass_in_one_colour_bin() -> None:
    rgb = np.zeros((80, 100, 3), dtype=np.uint8)
    rgb[:] = (200, 40, 90)
    maps = frame_maps(RGBDFrame(rgb=rgb))
    params = _params(GraspRectangle(x=50.0, y=40.0, angle=-0.7, opening_px=40.0, jaw_px=20.0))
    hist = strip_histograms(maps, params, strip_samples(params, maps.region))[0]
    for channel in (0, 1):  # colour.Cb, colour.Cr
        assert (hist[channel].max(axis=-1) == 1.0).all()
        assert len(set(hist[channel].argmax(axis=-1))) == 1
    assert (hist[17:] == 0).all()  # no depth: the cloud cues have no valid sample


def test_missing_cloud_samples_do_not_vote() -> None:
    frame = make_scene(seed=2, small=True).sample.frame
    maps = frame_maps(frame)
    depth_cue = maps.bins[17].copy()
    maps.bins[17, :, :60] = MISSING_BIN  # the depth cue is unknown on the left half of the rectangle
    params = _params(GraspRectangle(x=60.2, y=60.2, angle=math.pi / 2, opening_px=40.0, jaw_px=20.0))
    samples = strip_samples(params, maps.region)
    hist = strip_histograms(maps, params, samples)[0]
    np.testing.assert_allclose(hist[17].sum(axis=-1), 1.0, atol=1e-6)
    # The right half alone decides: compare with a count over the samples that stayed valid.
    for strip in range(3):
        cols, rows = samples.cols[0][samples.strip == strip], samples.rows[0][samples.strip == strip]
        kept = (cols >= 60) & (depth_cue[rows, cols] != MISSING_BIN)
        expected = np.bincount(depth_cue[rows[kept], cols[kept]], minlength=15) / kept.sum()
        np.testing.assert_allclose(hist[17, strip], expected, atol=1e-6)


def test_features_turn_with_the_image() -> None:
    """Turning the image a quarter and the rectangle with it gives the same strip histograms: the sampling, the
    filters and the channel permutation all commute with the turn."""
    rgb = make_scene(seed=5, small=True).sample.frame.rgb
    h, w = rgb.shape[:2]
    rect = GraspRectangle(x=70.37, y=52.81, angle=math.radians(23.0), opening_px=37.3, jaw_px=15.1)
    # np.rot90 (counter-clockwise on screen) sends pixel (x, y) to (y, w - 1 - x) and turns directions by -90°.
    turned_rect = GraspRectangle(
        x=rect.y, y=w - 1 - rect.x, angle=rect.angle - math.pi / 2, opening_px=37.3, jaw_px=15.1
    )
    hists = []
    for image, r in ((rgb, rect), (np.ascontiguousarray(np.rot90(rgb)), turned_rect)):
        maps = frame_maps(RGBDFrame(rgb=image), Region.whole(image.shape[:2]))
        params = _params(r)
        hists.append(strip_histograms(maps, params, strip_samples(params, maps.region)))
    np.testing.assert_array_equal(hists[0], hists[1])
    assert h != w  # a real turn of a non-square image, not a no-op


@pytest.mark.parametrize(
    ("top", "mid", "bot", "expected"),
    [
        (0.5, 0.5, 0.5, (1.0, 1.0, 0.51)),
        (0.0, 0.0, 0.0, (1.0, 1.0, RATIO_EPSILON)),
        (1.0, 0.0, 0.0, ((1 + RATIO_EPSILON) / RATIO_EPSILON, 1.0, 1 + RATIO_EPSILON)),
    ],
)
def test_ratio_features(top: float, mid: float, bot: float, expected: tuple[float, float, float]) -> None:
    hist = np.array([[top], [mid], [bot]], dtype=np.float32)  # (3 strips, 1 bin)
    np.testing.assert_allclose(ratio_features(hist)[:, 0], expected, rtol=1e-5)
