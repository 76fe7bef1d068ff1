from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.features.context import CONTEXT_NAMES, context_features
from app.core.features.extract import extract, maps_for
from app.core.features.maps import frame_maps
from app.core.features.registry import feature_set
from app.core.features.strips import strip_samples
from app.core.foreground import find_foreground
from app.core.rgbd import RGBDFrame
from tests.factories import KINECT, make_scene


def _bar_frame() -> tuple[RGBDFrame, np.ndarray]:
    """A horizontal bar 120 × 24 px on a plane: its major axis along +x."""
    rgb = np.full((200, 300, 3), 220, dtype=np.uint8)
    mask = np.zeros((200, 300), dtype=bool)
    mask[88:112, 90:210] = True
    rgb[mask] = (40, 40, 160)
    depth = np.where(mask, 0.77, 0.8).astype(np.float32)
    return RGBDFrame(rgb=rgb, depth_m=depth, intrinsics=KINECT), mask


@pytest.mark.parametrize(
    ("angle_deg", "cos2"),
    [(90.0, -1.0), (0.0, 1.0), (45.0, 0.0)],  # closing across the bar, along it, diagonal
)
def test_axis_feature_measures_the_closing_axis_against_the_object(angle_deg: float, cos2: float) -> None:
    frame, mask = _bar_frame()
    params = np.array([[150.0, 100.0, math.radians(angle_deg), 72.0, 20.0]])
    maps = frame_maps(frame, foreground=mask)
    features = context_features(frame, maps, params, strip_samples(params, maps.region))[0]
    named = dict(zip(CONTEXT_NAMES, features, strict=True))
    assert named["ctx.axis.cos2"] == pytest.approx(cos2, abs=0.05)
    assert named["ctx.axis.anisotropy"] > 0.5  # a bar, seen through a 108 px window
    if angle_deg == 90.0:  # the jaws close from off the bar onto it: the middle strip is on it, the jaws off
        assert named["ctx.fg.mid"] == pytest.approx(1.0) and named["ctx.fg.top"] < 0.2 and named["ctx.fg.bot"] < 0.2
    assert named["geom.opening_m"] == pytest.approx(72 * 0.77 / 525, rel=0.05)


def test_no_object_in_the_window_gives_zeros() -> None:
    frame, mask = _bar_frame()
    params = np.array([[30.0, 30.0, 0.0, 20.0, 10.0]])
    maps = frame_maps(frame, foreground=mask)
    features = context_features(frame, maps, params, strip_samples(params, maps.region))[0]
    assert (features[:8] == 0).all()


def test_plus_feature_set_extends_the_thesis_set() -> None:
    plus, thesis = feature_set("plus-v1"), feature_set("thesis-v1")
    assert plus.size == 2120 and plus.names[:2110] == thesis.names and plus.context
    sample = make_scene(seed=7).sample
    rects = list(sample.positives) + list(sample.negatives)
    full = extract(sample.frame, rects, feature_set_name="plus-v1")
    assert full.shape == (len(rects), 2120) and np.isfinite(full).all()
    np.testing.assert_array_equal(full[:, :2110], extract(sample.frame, rects))
    # Synthetic positives close across their object: middle strip on it, closing axis across its length.
    positives = full[: len(sample.positives), 2110:]
    assert (positives[:, 1] > 0.9).mean() > 0.8
    assert (positives[:, 3] < 0).mean() > 0.8


def test_context_needs_a_foreground() -> None:
    frame, _ = _bar_frame()
    params = np.array([[150.0, 100.0, 0.0, 48.0, 20.0]])
    maps = maps_for(frame, params)
    with pytest.raises(ValueError, match="foreground"):
        context_features(frame, maps, params, strip_samples(params, maps.region))


def test_moment_integrals_equal_opencv_integrals_of_the_moment_planes() -> None:
    """The compiled one-pass integrals against the planes-then-cv2.integral formulation they replace."""
    import cv2

    from app.core.features.context import _moment_integrals

    mask = np.random.default_rng(0).random((37, 53)) > 0.6
    x0, y0 = 211, 140
    ys, xs = np.mgrid[0:37, 0:53].astype(np.float64)
    xs, ys = xs + x0, ys + y0
    m = mask.astype(np.float64)
    planes = np.stack([m, m * xs, m * ys, m * xs * xs, m * ys * ys, m * xs * ys], axis=-1)
    np.testing.assert_array_equal(_moment_integrals(mask, x0, y0), cv2.integral(planes, sdepth=cv2.CV_64F))


def test_a_rectangles_context_does_not_depend_on_its_batch() -> None:
    """The window around a rectangle reaches beyond the region its batch spans: alone, its maps cover it and
    little else, beside a far rectangle they cover both; its features must be the same bits either way, as they
    are over the whole frame's maps (what the detector's wider search region gives)."""
    frame, _ = _bar_frame()
    objects = find_foreground(frame).objects  # what extract finds itself
    near = np.array([[100.0, 100.0, 0.0, 60.0, 20.0]])  # on the bar's left end: its window holds more of the bar
    far = np.array([[280.0, 180.0, 0.3, 20.0, 10.0]])
    alone = extract(frame, near, feature_set_name="plus-v1")
    batched = extract(frame, np.vstack([near, far]), feature_set_name="plus-v1")[:1]
    whole = extract(frame, near, feature_set_name="plus-v1", maps=frame_maps(frame, foreground=objects))
    np.testing.assert_array_equal(alone, batched)
    np.testing.assert_array_equal(alone[:, 2110:], whole[:, 2110:])
    named = dict(zip(CONTEXT_NAMES, alone[0, 2110:], strict=True))
    assert named["ctx.offset.closing"] > 0.1  # the bar's centroid in the window lies to the right, along +x


def test_no_rectangles_give_no_window_moments() -> None:
    from app.core.features.context import _window_moments

    _, mask = _bar_frame()
    assert _window_moments(mask, np.zeros((0, 5))).shape == (0, 7)
