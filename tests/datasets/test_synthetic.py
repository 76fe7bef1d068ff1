from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.rectangles import angle_difference
from tests.factories import make_scene


def test_same_seed_same_scene_other_seed_other_scene() -> None:
    a, b, c = make_scene(5), make_scene(5), make_scene(6)
    np.testing.assert_array_equal(a.sample.frame.rgb, b.sample.frame.rgb)
    np.testing.assert_array_equal(a.sample.frame.depth_m, b.sample.frame.depth_m)
    assert a.sample.positives == b.sample.positives
    assert not np.array_equal(a.sample.frame.rgb, c.sample.frame.rgb)


@pytest.mark.parametrize("seed", range(8))
def test_labels_follow_the_objects(seed: int) -> None:
    scene = make_scene(seed)
    sample, index = scene.sample, scene.object_index
    assert 1 <= len(scene.objects) <= 3 and sample.mask is not None
    assert set(np.unique(index)) == set(range(len(scene.objects) + 1)), "every object is visible"
    for rect in sample.positives:
        owner = index[round(rect.y), round(rect.x)]
        assert owner > 0, "a positive's centre lies on an object"
        obj = scene.objects[owner - 1]
        # Closing axis across the object's long axis (square-ish boxes may also be grasped along it).
        across = math.degrees(angle_difference(rect.angle, obj.yaw_rad + math.pi / 2))
        assert across <= 5.0 + 1e-9 or (
            obj.kind == "box" and math.degrees(angle_difference(rect.angle, obj.yaw_rad)) < 1e-9
        )
        # Both ends of the closing axis clear the object: the jaws start on the table.
        ux, uy = math.cos(rect.angle), math.sin(rect.angle)
        for s in (-1, 1):
            x, y = rect.x + s * ux * rect.opening_px / 2, rect.y + s * uy * rect.opening_px / 2
            if 0 <= round(y) < index.shape[0] and 0 <= round(x) < index.shape[1]:
                assert index[round(y), round(x)] != owner
    off_object = [r for r in sample.negatives if index[round(r.y), round(r.x)] == 0]
    assert len(off_object) >= 1, "some negatives lie on the bare table"


def test_depth_is_kinect_like() -> None:
    scene = make_scene(2, n_objects=2)
    depth, index = scene.sample.frame.depth_m, scene.object_index
    table = depth[(index == 0) & np.isfinite(depth)]
    assert table.mean() == pytest.approx(scene.camera_height_m, abs=0.002)
    assert 0.0005 < table.std() < 0.005, "noise of a millimetre or two at 0.75 m"
    assert np.allclose(table * 1000, np.round(table * 1000), atol=1e-3), "1 mm quantisation"
    holes = np.isnan(depth)
    assert 0 < holes.mean() < 0.05
    for k, obj in enumerate(scene.objects, start=1):
        top = np.nanmin(np.where(index == k, depth, np.nan))
        assert scene.camera_height_m - top == pytest.approx(obj.height_m, abs=0.01)


def test_background_is_the_empty_table() -> None:
    scene = make_scene(4)
    frame = scene.sample.frame
    assert frame.background_rgb is not None
    table = scene.object_index == 0
    diff = np.abs(frame.rgb.astype(int) - frame.background_rgb.astype(int))
    assert diff[table].mean() < 5 < diff[~table].mean()
