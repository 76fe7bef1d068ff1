from __future__ import annotations

import cv2
import numpy as np
import pytest

from app.core.features.maps import Region
from app.core.foreground import ForegroundConfig, _border_pieces, find_foreground
from app.core.rgbd import RGBDFrame
from app.errors import NoObjectFound
from tests.factories import make_grasp_model, make_scene


@pytest.fixture(scope="module")
def scene():
    return make_scene(seed=200, n_objects=1)


def _overlap(found: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """(share of the object found, share of the found pixels on the object)."""
    both = (found & truth).sum()
    return both / truth.sum(), both / max(found.sum(), 1)


@pytest.mark.parametrize(
    ("make_frame", "source"),
    [
        (lambda f: f, "background"),
        (lambda f: RGBDFrame(rgb=f.rgb, depth_m=f.depth_m, intrinsics=f.intrinsics), "depth+colour"),
        (lambda f: RGBDFrame(rgb=f.rgb), "colour"),
    ],
)
def test_each_source_finds_the_object(scene, make_frame, source: str) -> None:
    frame = make_frame(scene.sample.frame)
    foreground = find_foreground(frame)
    assert foreground.source == source
    recall, precision = _overlap(foreground.mask, scene.sample.mask)
    assert recall > 0.6 and precision > 0.6, (recall, precision)
    ys, xs = np.nonzero(scene.sample.mask)
    region = foreground.region
    assert region.x0 <= np.median(xs) < region.x1 and region.y0 <= np.median(ys) < region.y1


def test_user_mask_and_roi_are_taken_as_given(scene) -> None:
    frame = scene.sample.frame
    mask = np.zeros(frame.shape, dtype=bool)
    mask[100:150, 200:260] = True
    by_mask = find_foreground(frame, mask=mask)
    assert by_mask.source == "mask" and (by_mask.mask == mask).all()
    assert by_mask.region == Region(200, 100, 260, 150)
    by_roi = find_foreground(frame, roi=Region(10, 20, 50, 60), margin_px=5)
    assert by_roi.source == "roi" and by_roi.region == Region(5, 15, 55, 65)


def test_an_empty_scene_has_no_object() -> None:
    rgb = np.full((120, 160, 3), 200, dtype=np.uint8)
    depth = np.full((120, 160), 0.8, dtype=np.float32)
    with pytest.raises(NoObjectFound):
        find_foreground(RGBDFrame(rgb=rgb, depth_m=depth))
    with pytest.raises(NoObjectFound):
        find_foreground(RGBDFrame(rgb=rgb), mask=np.zeros((120, 160), dtype=bool))


def test_border_pieces_frees_what_a_depth_edge_parts_from_the_border() -> None:
    raw = np.zeros((60, 80), dtype=bool)
    raw[0:10, :] = True  # a band along the top border (a wall's rim)
    raw[10:40, 30:50] = True  # a blob that has run into it
    raw[45:55, 5:15] = True  # a blob clear of the border
    smooth = np.ones(raw.shape, dtype=bool)
    smooth[10, 30:50] = False  # the depth edge between the band and the first blob
    freed = _border_pieces(raw, smooth, min_area_px=20)
    n, labels = cv2.connectedComponents(freed.view(np.uint8), connectivity=8)
    blob, band, clear = labels[25, 40], labels[2, 40], labels[50, 10]
    assert n == 4 and len({blob, band, clear}) == 3 and 0 not in {blob, band, clear}
    assert freed[11:40, 30:50].all() and (freed[45:55, 5:15] == raw[45:55, 5:15]).all()
    # Without a depth edge nothing is parted, and a mask clear of the border is returned as it is.
    assert (_border_pieces(raw, np.ones(raw.shape, dtype=bool), min_area_px=20) == raw).all()
    inside = np.zeros_like(raw)
    inside[20:30, 20:30] = True
    assert _border_pieces(inside, smooth, min_area_px=20) is inside


def test_a_model_records_border_pieces_in_its_fingerprint_only_when_on() -> None:
    # Off, the text is the one models recorded before the option existed, so their fingerprints still match.
    before = "ForegroundConfig(support_outline=True, table_contrast=True, contrast_mads=8.0, min_contrast=18.0)"
    assert ForegroundConfig().fingerprint_text() == before
    assert ForegroundConfig(border_pieces=True).fingerprint_text() == before[:-1] + ", border_pieces=True)"
    model = make_grasp_model(seed=5)
    fingerprints = set()
    for config in (None, ForegroundConfig(), ForegroundConfig(border_pieces=True)):
        model.foreground_config = config
        fingerprints.add(model.fingerprint())
    assert len(fingerprints) == 3
