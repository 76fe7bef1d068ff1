from __future__ import annotations

import contextlib

import numpy as np
import pytest

from app.core.depth_cues import depth_cues, every, working_step
from app.core.foreground import LEGACY_FOREGROUND, ForegroundConfig, find_foreground, frame_depth_cues
from app.core.rgbd import RGBDFrame, clean_depth
from app.datasets.cornell import CornellDataset
from tests.factories import make_scene

CURRENT = ForegroundConfig()


@pytest.fixture(scope="module")
def frame() -> RGBDFrame:
    """A synthetic scene of two objects without its background image (the depth + colour foreground, then)."""
    scene = make_scene(seed=210, n_objects=2).sample.frame
    return RGBDFrame(rgb=scene.rgb, depth_m=scene.depth_m, intrinsics=scene.intrinsics)


@pytest.mark.parametrize(("shape", "step"), [((480, 640), 2), ((1024, 1024), 3), ((240, 320), 1), ((120, 160), 1)])
def test_working_step_follows_the_longer_side(shape: tuple[int, int], step: int) -> None:
    assert working_step(shape) == step


@pytest.mark.parametrize("shape", [(480, 640), (481, 639), (480, 640, 3), (31, 47, 3)])
@pytest.mark.parametrize("step", [1, 2, 3])
def test_every_picks_every_step_th_pixel(shape: tuple[int, ...], step: int) -> None:
    image = np.random.default_rng(step).integers(0, 256, size=shape, dtype=np.uint8)
    picked = every(image, step)
    assert picked.flags.c_contiguous
    np.testing.assert_array_equal(picked, image[::step, ::step])


@pytest.mark.parametrize("config", [CURRENT, LEGACY_FOREGROUND], ids=["current", "legacy"])
def test_cues_found_beforehand_give_the_same_foreground(frame: RGBDFrame, config: ForegroundConfig) -> None:
    # As the service finds them: from the depth alone, cleaned as the frame holds it, before the frame exists.
    cues = depth_cues(clean_depth(frame.depth_m), frame.intrinsics, legacy=config == LEGACY_FOREGROUND)
    given = find_foreground(frame, config=config, depth_cues=cues)
    found = find_foreground(frame, config=config)
    assert found.source == given.source == "depth+colour"
    for a, b in ((found.mask, given.mask), (found.objects, given.objects), (found.labels, given.labels)):
        np.testing.assert_array_equal(a, b)
    assert found.region == given.region


@pytest.mark.real_data
def test_cues_on_real_cornell_frames_give_the_same_foreground(cornell_dir) -> None:
    dataset = CornellDataset(cornell_dir)
    for sample_id in ("pcd0100", "pcd0145", "pcd0150"):
        frame = dataset.load(sample_id).frame
        cues = frame_depth_cues(frame, CURRENT)
        given = find_foreground(frame, depth_cues=cues)
        np.testing.assert_array_equal(find_foreground(frame).labels, given.labels)


@pytest.mark.parametrize(
    ("change", "expectation"),
    [
        ("none", contextlib.nullcontext()),
        ("another depth", pytest.raises(ValueError, match="not those of this frame")),
        ("the legacy cues", pytest.raises(ValueError, match="not those of this frame")),
        ("another shape", pytest.raises(ValueError, match="not those of this frame")),
    ],
)
def test_cues_of_another_depth_or_config_are_refused(frame: RGBDFrame, change: str, expectation) -> None:
    depth = frame.depth_m
    if change == "another depth":
        depth = depth + np.float32(0.01)
    elif change == "another shape":
        depth = depth[:-2]
    cues = depth_cues(clean_depth(depth), frame.intrinsics, legacy=change == "the legacy cues")
    with expectation:
        find_foreground(frame, depth_cues=cues)


def test_cues_are_ignored_where_the_request_says_where_the_object_is(frame: RGBDFrame) -> None:
    other = depth_cues(clean_depth(frame.depth_m + np.float32(0.01)), frame.intrinsics, legacy=False)
    mask = np.zeros(frame.shape, dtype=bool)
    mask[100:150, 200:260] = True
    assert (find_foreground(frame, mask=mask, depth_cues=other).mask == mask).all()


def test_a_frame_holds_its_depth_as_clean_depth_gives_it() -> None:
    depth = np.array([[0.5, 0.0, -1.0], [np.inf, np.nan, 1.25]], dtype=np.float64)
    cleaned = clean_depth(np.tile(depth, (11, 11)))
    frame = RGBDFrame(rgb=np.zeros((22, 33, 3), np.uint8), depth_m=cleaned)
    assert cleaned.dtype == np.float32 and frame.depth_m is not cleaned
    np.testing.assert_array_equal(frame.depth_m.view(np.uint32), cleaned.view(np.uint32))
    assert np.isnan(cleaned[0, 1:3]).all() and np.isnan(cleaned[1, :2]).all()
    assert frame_depth_cues(RGBDFrame(rgb=np.zeros((22, 33, 3), np.uint8)), CURRENT) is None
