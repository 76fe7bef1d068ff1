from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.core.features.extract import extract, maps_for, rectangle_params
from app.core.features.maps import frame_maps
from app.core.features.registry import FEATURE_NAMES, feature_groups, feature_set
from app.core.rectangles import GraspRectangle
from app.core.rgbd import RGBDFrame
from app.datasets.cornell import CornellDataset
from tests.factories import make_scene

GROUPS = feature_groups()


def _labelled(seed: int) -> tuple[RGBDFrame, list[GraspRectangle], int]:
    sample = make_scene(seed=seed).sample
    return sample.frame, list(sample.positives) + list(sample.negatives), len(sample.positives)


def test_shape_finiteness_and_determinism() -> None:
    frame, rects, _ = _labelled(11)
    first = extract(frame, rects)
    assert first.shape == (len(rects), len(FEATURE_NAMES)) == (len(rects), 2110)
    assert first.dtype == np.float32
    assert np.isfinite(first).all()
    np.testing.assert_array_equal(first, extract(frame, rects))
    np.testing.assert_array_equal(first[:, GROUPS["geom"]], rectangle_params(rects)[:, 3:5].astype(np.float32))


def test_given_maps_give_the_same_vectors() -> None:
    frame, rects, _ = _labelled(12)
    np.testing.assert_array_equal(extract(frame, rects), extract(frame, rects, maps=frame_maps(frame)))
    params = rectangle_params(rects)
    np.testing.assert_array_equal(extract(frame, params), extract(frame, rects, maps=maps_for(frame, params)))


def test_rgb_only_frames_and_rectangles_off_the_image_stay_finite() -> None:
    frame, rects, _ = _labelled(13)
    off_image = GraspRectangle(x=2.0, y=3.0, angle=0.4, opening_px=80.0, jaw_px=30.0)
    features = extract(RGBDFrame(rgb=frame.rgb), [*rects, off_image])
    assert np.isfinite(features).all()
    for group in ("cloud.depth", "cloud.normal", "cloud.curvature", "vfh"):
        assert (features[:, GROUPS[group]] == 0).all(), group
    colour = features[:, GROUPS["img.colour"]].reshape(-1, 2, 3, 15).sum(axis=-1)  # (n, channel, strip)
    np.testing.assert_allclose(colour[:-1], 1.0, atol=1e-6)
    # The off-image rectangle's top strip lies wholly outside the frame: no votes, zeros, not NaN.
    np.testing.assert_allclose(colour[-1], [[0.0, 1.0, 1.0]] * 2, atol=1e-6)


def test_empty_batch_and_bad_parameters() -> None:
    frame, _, _ = _labelled(14)
    assert extract(frame, []).shape == (0, 2110)
    with pytest.raises(ValueError, match=r"\(n, 5\)"):
        extract(frame, np.zeros((3, 4)))


def test_fpfh_feature_set() -> None:
    frame, rects, _ = _labelled(15)
    features = extract(frame, rects[:4], feature_set_name="thesis-fpfh-v1")
    assert features.shape == (4, feature_set("thesis-fpfh-v1").size)
    np.testing.assert_allclose(features[:, 1800:1833].sum(axis=1), 1.0, rtol=1e-5)


def test_synthetic_positives_hold_the_object_in_their_middle_strip() -> None:
    """A synthetic positive closes across an object: its middle strip stands out of the table (high relief bins),
    more than its jaw strips do."""
    frame, rects, n_pos = _labelled(16)
    relief = extract(frame, rects[:n_pos])[:, GROUPS["cloud.depth"]].reshape(n_pos, 3, 15)
    mean_bin = (relief * np.arange(15)).sum(axis=-1)  # (n, strip)
    assert (mean_bin[:, 1] > mean_bin[:, [0, 2]].max(axis=1)).mean() >= 0.8


@pytest.mark.real_data
def test_real_cornell_features_are_finite_and_positives_hold_something(cornell_dir: Path) -> None:
    dataset = CornellDataset(cornell_dir)
    relief_mid_minus_jaws = []
    for sample_id in dataset.sample_ids[::7]:
        sample = dataset.load(sample_id)
        features = extract(sample.frame, list(sample.positives) + list(sample.negatives))
        assert np.isfinite(features).all()
        relief = features[: len(sample.positives), GROUPS["cloud.depth"]].reshape(-1, 3, 15)
        mean_bin = (relief * np.arange(15)).sum(axis=-1)
        relief_mid_minus_jaws += list(mean_bin[:, 1] - mean_bin[:, [0, 2]].mean(axis=1))
    assert np.median(relief_mid_minus_jaws) > 0
