from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.features.geometry import middle_depth_m, rectangle_size_m
from app.core.rectangles import GraspRectangle
from tests.factories import KINECT


def test_size_on_a_frontal_plane() -> None:
    depth = np.full((480, 640), 0.75, dtype=np.float32)
    rects = [
        GraspRectangle(x=320.0, y=240.0, angle=0.0, opening_px=70.0, jaw_px=35.0),
        GraspRectangle(x=300.0, y=200.0, angle=math.radians(50), opening_px=70.0, jaw_px=35.0),
    ]
    params = np.array([r.as_array() for r in rects])
    size = rectangle_size_m(params, depth, KINECT)
    # fx = fy = 525 px: 70 px at 0.75 m is 0.1 m whatever the angle.
    np.testing.assert_allclose(size, [[0.1, 0.05], [0.1, 0.05]], rtol=1e-6)


def test_middle_strip_decides_the_depth_and_no_depth_gives_nan() -> None:
    depth = np.full((100, 100), 0.9, dtype=np.float32)
    depth[40:60, 40:60] = 0.6  # an object under the middle strip only
    params = np.array([[50.0, 50.0, 0.0, 60.0, 12.0], [50.0, 50.0, 0.0, 60.0, 12.0], [500.0, 500.0, 0.0, 60.0, 12.0]])
    depth_nan = depth.copy()
    depth_nan[:] = np.nan
    assert middle_depth_m(params[:1], depth)[0] == pytest.approx(0.6)
    assert np.isnan(middle_depth_m(params[1:2], depth_nan)[0])
    assert np.isnan(rectangle_size_m(params[2:], depth, KINECT)).all()  # off the image
