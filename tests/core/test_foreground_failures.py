"""The foreground's failure classes (issue #11), staged on synthetic scenes and on real Cornell development frames:
a distractor beyond the table's edge, a thin pale object, a low-contrast object, several objects at once, and an
object standing against a wall that reaches the image border.

Each case also runs the foreground as it was before the support surface (``LEGACY_FOREGROUND``) and checks that it
fails there, so the staging reproduces the failure rather than passing whatever the foreground does."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from app.core.foreground import LEGACY_FOREGROUND, ForegroundConfig, find_foreground
from app.core.rgbd import CameraIntrinsics, RGBDFrame
from app.core.support import support_surface
from app.datasets.cornell import CornellDataset
from app.errors import NoObjectFound
from tests.factories import KINECT, make_scene
from tests.scene_edits import beyond_the_edge, erase, paste, rectangle_mask

DISTRACTOR_WH = (24, 70)
DARK = (45, 40, 40)


def _with_floor(frame: RGBDFrame, obj: NDArray[np.bool_], seed: int) -> RGBDFrame:
    """A synthetic frame whose third away from the object is a floor 0.45 m below the table (beyond the table's
    edge), a little darker than the table."""
    assert frame.depth_m is not None
    rng = np.random.default_rng(seed)
    rgb, depth = frame.rgb.copy(), frame.depth_m.copy()
    width = frame.shape[1]
    floor = np.s_[:, : width // 3] if np.nonzero(obj)[1].mean() > width / 2 else np.s_[:, width * 2 // 3 :]
    darker = rgb[floor].astype(np.float32) - 25 + rng.normal(0, 2, size=rgb[floor].shape)
    rgb[floor] = np.clip(darker, 0, 255).astype(np.uint8)
    depth[floor] += 0.45
    return RGBDFrame(rgb=rgb, depth_m=depth, intrinsics=frame.intrinsics)


def _synthetic() -> tuple[RGBDFrame, NDArray[np.bool_]]:
    scene = make_scene(seed=210, n_objects=1)
    assert scene.sample.mask is not None
    return _with_floor(scene.sample.frame, scene.sample.mask, seed=211), scene.sample.mask


def _cornell(sample_id: str) -> tuple[RGBDFrame, NDArray[np.bool_]]:
    from tests.conftest import SHARED_DATA

    root = SHARED_DATA / "cornell"
    if not Path(root).is_dir():
        pytest.skip(f"real data not present: {root}")
    frame = CornellDataset(root).load(sample_id).frame
    return frame, find_foreground(frame).mask  # the object, as found on the clean frame


SCENES = [
    pytest.param(_synthetic, id="synthetic"),
    pytest.param(lambda: _cornell("pcd0100"), id="cornell-pcd0100-remote", marks=pytest.mark.real_data),
    pytest.param(lambda: _cornell("pcd0130"), id="cornell-pcd0130-marker", marks=pytest.mark.real_data),
]


def _table_spot(
    frame: RGBDFrame, avoid: NDArray[np.bool_], size_wh: tuple[int, int], clearance_px: int = 20
) -> tuple[float, float]:
    """A centre on the table's level surface with half a box's length and ``clearance_px`` more of table around
    it, that far from ``avoid`` too: the free spot nearest the middle of the table."""
    assert frame.depth_m is not None and frame.intrinsics is not None
    camera = frame.intrinsics
    half = CameraIntrinsics(camera.fx / 2, camera.fy / 2, camera.cx / 2, camera.cy / 2)
    support = support_surface(np.ascontiguousarray(frame.depth_m[::2, ::2]), half)
    assert support is not None
    reach = (max(size_wh) // 2 + clearance_px) // 2  # half-resolution pixels
    kernel = np.ones((2 * reach + 1, 2 * reach + 1), np.uint8)
    free = cv2.erode(support.surface.view(np.uint8), kernel) > 0
    free &= cv2.dilate(avoid[::2, ::2].view(np.uint8), kernel) == 0
    ys, xs = np.nonzero(free)
    assert xs.size, "the staging needs free table"
    cy, cx = np.nonzero(support.surface)
    pick = int(np.argmin(np.hypot(xs - cx.mean(), ys - cy.mean())))
    return 2.0 * xs[pick], 2.0 * ys[pick]


def _empty(frame: RGBDFrame, obj: NDArray[np.bool_]) -> RGBDFrame:
    """The frame without its object: erased over the object and whatever either foreground joined to it (its
    shadow, the old colour cue's halo)."""
    return erase(frame, obj | find_foreground(frame, config=LEGACY_FOREGROUND).mask)


def _share(found: NDArray[np.bool_], target: NDArray[np.bool_]) -> float:
    return float((found & target).sum() / target.sum())


@pytest.mark.parametrize("make", SCENES)
def test_a_distractor_beyond_the_table_edge_is_never_the_object(make) -> None:
    frame, obj = make()
    empty = _empty(frame, obj)
    # Well clear of the table's edge where there is room (the edge's own relief would swallow it), else close.
    spot = beyond_the_edge(empty, DISTRACTOR_WH, margin_px=40) or beyond_the_edge(empty, DISTRACTOR_WH)
    assert spot is not None, "the staging needs room beyond the table's edge"
    distractor = rectangle_mask(frame.shape, spot, DISTRACTOR_WH, 0)
    # With the object on the table, the object is found and the distractor is not.
    found = find_foreground(paste(frame, distractor, (0, 0, 0), 0.06, seed=1, colour=DARK))
    assert _share(found.objects, distractor) == 0.0 and _share(found.mask, obj) > 0.6
    # On an empty table there is no object to find: the old foreground took what lay beyond the edge.
    staged = paste(empty, distractor, (0, 0, 0), 0.06, seed=1, colour=DARK)
    old = find_foreground(staged, config=LEGACY_FOREGROUND)
    outline = support_surface(np.ascontiguousarray(staged.depth_m[::2, ::2]))
    assert outline is not None
    beyond = ~np.kron(outline.outline, np.ones((2, 2), dtype=bool))[: frame.shape[0], : frame.shape[1]]
    assert _share(beyond, old.mask) > 0.5, "the old foreground chose something beyond the table's edge"
    with pytest.raises(NoObjectFound):
        find_foreground(staged)


@pytest.mark.parametrize("make", SCENES)
@pytest.mark.parametrize(
    ("size_wh", "angle_deg", "shift", "height_m"),
    [
        pytest.param((110, 9), 30.0, (-18, -18, -15), 0.004, id="thin-pale-bar"),
        pytest.param((50, 40), -20.0, (-15, -15, -15), 0.005, id="low-contrast-box"),
    ],
)
def test_a_flat_low_contrast_object_is_found_by_its_contrast_with_the_table(
    make, size_wh: tuple[int, int], angle_deg: float, shift: tuple[int, int, int], height_m: float
) -> None:
    frame, obj = make()
    empty = _empty(frame, obj)
    target = rectangle_mask(frame.shape, _table_spot(empty, obj, size_wh), size_wh, angle_deg)
    staged = paste(empty, target, shift, height_m, seed=2)
    assert _share(find_foreground(staged).mask, target) > 0.6
    try:
        missed = _share(find_foreground(staged, config=LEGACY_FOREGROUND).mask, target) < 0.2
    except NoObjectFound:
        missed = True
    assert missed, "neither relief nor the fixed colour threshold sees it"


@pytest.mark.parametrize("make", SCENES)
def test_several_objects_are_each_labelled(make) -> None:
    frame, obj = make()
    size_wh = (60, 24)
    # Well apart: parts of one object closer than NEAR_GAP (a handle, a lens) are merged into it.
    second = rectangle_mask(frame.shape, _table_spot(frame, obj, size_wh, clearance_px=60), size_wh, 10.0)
    found = find_foreground(paste(frame, second, (0, 0, 0), 0.03, seed=3, colour=(40, 60, 150)))
    assert found.n_objects >= 2 and found.labels is not None
    labels_on = {int(np.bincount(found.labels[m].ravel()).argmax()) for m in (obj, second)}
    assert labels_on == {1, 2} or (len(labels_on) == 2 and 0 not in labels_on)


def _box_against_a_wall(seed: int) -> tuple[RGBDFrame, NDArray[np.bool_], NDArray[np.bool_] | None]:
    """A synthetic frame: a table receding up the image, a board standing on it across the whole width (closer
    towards its top, the room 2.5 m away above it), and a red box standing on the table in front of the board,
    its top seen against the board's upper part."""
    rng = np.random.default_rng(seed)
    h, w = 480, 640
    y = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w))
    foot = 170
    depth = np.where(y < foot, 0.80 + 0.0006 * (h - foot) - 0.0004 * (foot - y), 0.80 + 0.0006 * (h - y))
    rgb = np.full((h, w, 3), 205, np.uint8)
    rgb[y < foot] = 215
    depth[y < 30], rgb[y < 30] = 2.5, 90
    box = np.zeros((h, w), dtype=bool)
    box[60:300, 280:350] = True
    depth[box] = depth[300, 315] - 0.20 + 0.0002 * (300 - y[box])
    rgb[box] = (180, 30, 60)
    noisy_depth = (depth + rng.normal(0, 0.0008, depth.shape)).astype(np.float32)
    noisy_rgb = np.clip(rgb + rng.normal(0, 2, rgb.shape), 0, 255).astype(np.uint8)
    return RGBDFrame(rgb=noisy_rgb, depth_m=noisy_depth, intrinsics=KINECT), box, box


def _cornell_box_against_the_board() -> tuple[RGBDFrame, NDArray[np.bool_], NDArray[np.bool_] | None]:
    """pcd0145: a cereal box standing in front of Cornell's white board, its top seen against the board: the
    labelled grasps' centres, and no object mask (Cornell has none)."""
    from tests.conftest import SHARED_DATA

    root = SHARED_DATA / "cornell"
    if not Path(root).is_dir():
        pytest.skip(f"real data not present: {root}")
    sample = CornellDataset(root).load("pcd0145")
    centres = np.zeros(sample.frame.shape, dtype=bool)
    for r in sample.positives:
        centres[round(r.y), round(r.x)] = True
    return sample.frame, centres, None


def _grown(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """``mask`` grown by 4 pixels: a grasp centred on the object's edge counts as on it."""
    return cv2.dilate(mask.view(np.uint8), np.ones((9, 9), np.uint8)).view(bool)


@pytest.mark.parametrize(
    "make",
    [
        pytest.param(lambda: _box_against_a_wall(seed=4), id="synthetic"),
        pytest.param(_cornell_box_against_the_board, id="cornell-pcd0145-cereal-box", marks=pytest.mark.real_data),
    ],
)
def test_border_pieces_find_an_object_against_a_wall_that_reaches_the_border(make) -> None:
    frame, centres, obj = make()
    found = find_foreground(frame, config=ForegroundConfig(border_pieces=True)).mask
    assert _share(_grown(found), centres) > 0.8
    if obj is not None:  # the object, and not the board with it
        assert _share(found, obj) > 0.9 and _share(obj, found) > 0.8
    # Without its pieces freed (the default), the object and the board's raised rim are one component touching the
    # border: dropped.
    try:
        old = find_foreground(frame).mask
        missed = _share(_grown(old), centres) < 0.2
    except NoObjectFound:
        missed = True
    assert missed, "the staging reproduces the failure"
