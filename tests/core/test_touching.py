"""Touching objects told apart by depth (:mod:`app.core.touching`), on ray-cast box scenes of known geometry."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.detector import DetectorConfig, GraspDetector
from app.core.foreground import find_foreground
from app.core.gripper import Gripper
from app.core.plate_edge import EDGE_REACH_M
from app.core.rgbd import RGBDFrame
from app.core.touching import TouchingConfig, jumps, separate_touching
from tests.factories import make_grasp_model
from tests.scene_geometry import Box, box_scene

#: Two boxes 2 mm apart, of heights 8 and 4 cm: one blob to the foreground.
PAIR = [Box((-0.021, 0.0), (0.04, 0.05), 0.08), Box((0.021, 0.0), (0.04, 0.05), 0.04)]


def test_a_depth_step_is_a_jump_and_a_smooth_surface_is_not() -> None:
    depth = np.full((20, 20), 0.7)
    depth[:, 10:] = 0.66  # a 4 cm step
    depth[5, 3] = np.nan
    edge = jumps(depth, 0.006)
    assert edge[:, 9:11].all() and not edge[:, :9][np.isfinite(depth[:, :9])].any()
    assert edge[5, 3]  # no depth: a jump too
    tilted = 0.7 + 0.002 * np.arange(20)[None, :] * np.ones((20, 1))  # 2 mm a pixel: a surface seen obliquely
    assert not jumps(tilted, 0.006).any()
    # A steep side steps by more than the fraction from every pixel to the next, quantised to millimetres: no jump
    # either, since no step stands out against those beside it.
    steep = np.round((0.6 + 0.0047 * np.arange(20)[None, :] * np.ones((20, 1))) * 1000) / 1000
    assert not jumps(steep, 0.006).any()


def test_absurd_depths_are_jumps_without_a_floating_point_warning() -> None:
    depth = np.full((6, 6), 0.7)
    depth[:, 3:] = 1e300  # (the service's own validation lets such a frame through to the fallback's split)
    with np.errstate(all="raise"):
        edge = jumps(depth, 0.006)
    assert edge[:, 2:4].all() and not edge[:, :2].any()


@pytest.mark.parametrize("millimetres", [False, True], ids=["exact", "quantised"])
def test_two_touching_boxes_of_different_heights_are_told_apart(millimetres: bool) -> None:
    frame, truth = box_scene(PAIR, tilt_deg=20.0)
    joined = find_foreground(frame)
    assert joined.n_objects == 1  # the foreground alone sees one object
    depth = np.round(frame.depth_m * 1000) / 1000 if millimetres else frame.depth_m  # (as a 16-bit PNG sends it)
    split = separate_touching(joined, RGBDFrame(rgb=frame.rgb, depth_m=depth, intrinsics=frame.intrinsics))
    assert split.n_objects == 2
    # The pieces cover the blob exactly, and each is mostly one box (the taller, larger in view, first).
    pieces = [split.object_mask(k) for k in (1, 2)]
    assert not (pieces[0] & pieces[1]).any() and np.array_equal(pieces[0] | pieces[1], joined.mask)
    for piece, box in zip(pieces, (1, 2), strict=True):
        assert np.mean(truth[piece & (truth > 0)] == box) > 0.95  # (the mask also holds a rim of the table)
    assert np.array_equal(split.mask, pieces[0]) and np.array_equal(split.objects, joined.objects)


def test_a_lone_box_and_a_users_mask_are_left_as_they_are() -> None:
    frame, _ = box_scene([Box((0.0, 0.0), (0.05, 0.04), 0.06)], tilt_deg=20.0)
    alone = find_foreground(frame)
    assert separate_touching(alone, frame) is alone
    given = find_foreground(frame, mask=alone.mask)
    assert separate_touching(given, frame) is given  # (no labels: one object, as the user said)


def test_the_config_is_validated() -> None:
    for bad in ({"jump_fraction": 0.0}, {"min_area_px": -1.0}, {"min_share": 1.5}):
        with pytest.raises(ValueError, match="need 0 <"):
            TouchingConfig(**bad)


def test_the_detector_checks_each_split_object_against_its_neighbour() -> None:
    frame, _ = box_scene(PAIR, tilt_deg=20.0)
    gripper = Gripper.preset("rethink_electric")
    detector = GraspDetector(make_grasp_model(3, n_trees=8))
    joined = detector.detect(frame, gripper=gripper, top_k=3)
    split = detector.detect(frame, gripper=gripper, top_k=3, separate_touching=True)
    assert len(joined.objects) == 1 and "neighbour_clearance_m" in joined.objects[0].checks_skipped
    assert len(split.objects) == 2
    assert all("neighbour_clearance_m" not in found.checks_skipped for found in split.objects)


#: A thin tall box (1.6 × 5 cm, 8 cm high) touching a square one (6.5 cm, 7 cm high), 2 mm apart: one blob, whose
#: every grasp a 6 cm gripper cannot execute (on the square box too wide; on the thin one far off the blob's middle,
#: or with a finger in the gap), while the thin box alone can be closed along its 5 cm side.
THIN_AND_SQUARE = [Box((-0.009, 0.0), (0.016, 0.05), 0.08), Box((0.0335, 0.0), (0.065, 0.065), 0.07)]
#: A gripper opening 6 cm (the simulated Baxter's, clients/baxter_sim).
SIX_CM = Gripper(max_opening_m=0.0596, plate_width_m=0.008, finger_depth_m=0.075, min_opening_m=0.0134, name="six_cm")


def test_when_every_candidate_is_vetoed_the_touching_objects_are_split_and_searched_again() -> None:
    frame, truth = box_scene(THIN_AND_SQUARE)
    model = make_grasp_model(3, n_trees=8)
    plain = GraspDetector(model, DetectorConfig(split_when_all_vetoed=False)).detect(frame, gripper=SIX_CM, top_k=3)
    assert len(plain.objects) == 1 and plain.objects[0].all_vetoed and plain.touching_split == "none"
    assert all(g.check is not None and g.check.vetoed for g in plain.grasps)
    detection = GraspDetector(model).detect(frame, gripper=SIX_CM, top_k=3)  # (on by default)
    assert detection.touching_split == "fallback" and len(detection.objects) == 2
    chosen = detection.chosen_object
    assert chosen is not None and not chosen.all_vetoed
    assert all(g.check is not None and g.check.vetoed is None for g in detection.grasps)
    # The answer is the thin box's, closed along its 5 cm side.
    on_box = chosen.mask & (truth > 0)
    assert np.mean(truth[on_box] == 1) > 0.95
    assert detection.best.check is not None and detection.best.check.width_m == pytest.approx(0.05, abs=0.003)
    assert "split" in detection.timings_ms


def test_the_fallback_leaves_an_executable_answer_and_an_unsplittable_object_as_they_are() -> None:
    model = make_grasp_model(3, n_trees=8)
    plain, fallback = GraspDetector(model, DetectorConfig(split_when_all_vetoed=False)), GraspDetector(model)
    fits, _ = box_scene([Box((0.0, 0.0), (0.035, 0.07), 0.06)], tilt_deg=20.0)
    # Two boxes 3 mm apart, 1 cm apart in height, seen 20° off vertical: 7.3 × 7 cm together, and no jump to split
    # them at.
    pair = [Box((-0.019, 0.0), (0.035, 0.07), 0.08), Box((0.019, 0.0), (0.035, 0.07), 0.07)]
    too_wide, _ = box_scene(pair, tilt_deg=20.0)
    for frame, expected in ((fits, "none"), (too_wide, "fallback_unused")):
        before, after = (d.detect(frame, gripper=SIX_CM, top_k=3) for d in (plain, fallback))
        assert after.touching_split == expected
        assert [g.rectangle for g in after.grasps] == [g.rectangle for g in before.grasps]
        assert [g.probability for g in after.grasps] == [g.probability for g in before.grasps]
        assert [g.check for g in after.grasps] == [g.check for g in before.grasps]
    assert fallback.detect(too_wide, gripper=SIX_CM, top_k=3).objects[0].all_vetoed
    # Without a gripper nothing is vetoed, and the fallback never runs; a request that splits says so.
    pair = box_scene(THIN_AND_SQUARE)[0]
    assert fallback.detect(pair, top_k=3).touching_split == "none"
    assert plain.detect(pair, gripper=SIX_CM, top_k=3, separate_touching=True).touching_split == "requested"


#: Three boxes 4.5 × 4 cm in a row, 2 mm apart, of heights 8, 7 and 8 cm: one blob 12.4 cm long.
ROW_OF_THREE = [Box((0.0, y), (0.045, 0.04), z) for y, z in ((-0.042, 0.08), (0.0, 0.07), (0.042, 0.08))]


def test_a_best_grasp_whose_object_reaches_past_the_edge_checks_is_searched_again_split_when_asked() -> None:
    frame, truth = box_scene(ROW_OF_THREE)
    model = make_grasp_model(3, n_trees=8)
    plain = GraspDetector(model).detect(frame, gripper=SIX_CM, top_k=3)
    reach = EDGE_REACH_M - SIX_CM.plate_width_m / 2
    assert plain.touching_split == "none" and len(plain.objects) == 1
    assert plain.best.check is not None and plain.best.check.edge_margin_m >= reach - 0.001  # blind past 5 cm
    split = GraspDetector(model, DetectorConfig(split_when_past_reach=True)).detect(frame, gripper=SIX_CM, top_k=3)
    assert split.touching_split == "past_reach" and len(split.objects) == 3
    assert split.best.check is not None and split.best.check.vetoed is None
    assert split.best.check.edge_margin_m < 0.02 + 0.001  # within one 4 cm box: at most 2 cm less half a plate
    chosen = split.chosen_object
    assert (
        chosen is not None
        and np.bincount(truth[chosen.mask & (truth > 0)]).max() > 0.95 * (chosen.mask & (truth > 0)).sum()
    )


def test_past_the_reach_with_nothing_split_the_answer_stands(monkeypatch: pytest.MonkeyPatch) -> None:
    """When the split parts nothing (here the splitter is replaced by one that never does), the answer is the
    unsplit one, field for field, and says the split was tried."""
    import app.core.detector as detector_module

    frame, _ = box_scene(ROW_OF_THREE)
    model = make_grasp_model(3, n_trees=8)
    # (Without piece_centres, which cuts the blob with the same splitter to measure the centre offsets.)
    before = GraspDetector(model, DetectorConfig(piece_centres=False)).detect(frame, gripper=SIX_CM, top_k=3)
    monkeypatch.setattr(detector_module, "split_touching", lambda foreground, frame: foreground)
    config = DetectorConfig(split_when_past_reach=True, piece_centres=False)
    after = GraspDetector(model, config).detect(frame, gripper=SIX_CM, top_k=3)
    assert after.touching_split == "past_reach_unused"
    assert [g.rectangle for g in after.grasps] == [g.rectangle for g in before.grasps]
    assert [g.check for g in after.grasps] == [g.check for g in before.grasps]


def test_with_pieces_a_grasp_on_the_shorter_of_two_touching_boxes_is_centred_on_its_own_top() -> None:
    """``GRASP_PIECE_CENTRES`` (``object_pieces``): the blob of two touching boxes (8 and 4 cm high) has one top,
    the taller box's, so a grasp through the middle of the shorter box reads ~4 cm off centre; measured from the
    top of its own piece it reads within 5 mm. A lone box does not split, and its offsets stay as they were."""
    from app.core.detector import object_pieces
    from app.core.grasp_checks import GraspChecker
    from app.core.strip_profile import ObjectShape

    frame, truth = box_scene(PAIR)
    joined = find_foreground(frame)
    pieces = object_pieces(joined, frame)
    assert pieces is not None and pieces.max() == 2
    rows, cols = np.nonzero(truth == 2)
    grasp = np.array([[cols.mean(), rows.mean(), np.pi / 2, 60.0, 15.0]])  # across the shorter box's 5 cm side
    gripper = Gripper.preset("rethink_electric")
    shape = ObjectShape.of(joined.mask)
    whole = GraspChecker(frame, shape, joined.objects, gripper).check(grasp).checks[0]
    own = GraspChecker(frame, shape, joined.objects, gripper, pieces=pieces).check(grasp).checks[0]
    assert whole.centre_offset_m == pytest.approx(0.042, abs=0.006)
    assert own.centre_offset_m < 0.005
    assert own.width_m == whole.width_m and own.clearance_m == whole.clearance_m  # nothing else changes
    lone_frame, _ = box_scene([Box((0.0, 0.0), (0.05, 0.04), 0.06)])
    assert object_pieces(find_foreground(lone_frame), lone_frame) is None


def test_the_detector_measures_offsets_on_pieces_only_when_configured() -> None:
    """With ``piece_centres`` the detector hands the blob's pieces to its checker: on the touching pair the same
    rectangles read other offsets (from their piece's top, not the blob's); on a lone box nothing changes."""
    frame, _ = box_scene(PAIR)
    gripper = Gripper.preset("rethink_electric")
    model = make_grasp_model(3, n_trees=8)
    plain, pieced = (
        GraspDetector(model, DetectorConfig(piece_centres=on)).detect(frame, gripper=gripper, top_k=5)
        for on in (False, True)
    )
    offsets = {g.rectangle: g.check.centre_offset_m for g in plain.grasps if g.check is not None}
    shared = [(offsets[g.rectangle], g.check.centre_offset_m) for g in pieced.grasps if g.rectangle in offsets]
    assert shared and any(abs(a - b) > 1e-4 for a, b in shared)
    lone, _ = box_scene([Box((0.0, 0.0), (0.05, 0.04), 0.06)])
    same = [
        GraspDetector(model, DetectorConfig(piece_centres=on)).detect(lone, gripper=gripper) for on in (False, True)
    ]
    assert same[0].grasps == same[1].grasps


def test_the_creases_found_by_hand_are_those_of_numpys_cross_and_sums() -> None:
    """``concave_creases`` computes its cross and dot products component by component, for speed: bit for bit
    what ``np.cross`` and ``np.sum`` over the last axis give, NaNs (no depth) included."""
    from app.core.touching import concave_creases

    rng = np.random.default_rng(0)
    points = rng.normal(size=(60, 80, 3)) * 0.02 + np.array([0.0, 0.0, 0.7])
    points[rng.random((60, 80)) < 0.05] = np.nan
    k = 2
    dx, dy = np.full(points.shape, np.nan), np.full(points.shape, np.nan)
    dx[:, k:-k] = points[:, 2 * k :] - points[:, : -2 * k]
    dy[k:-k, :] = points[2 * k :, :] - points[: -2 * k, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        normals = np.cross(dx, dy)
        normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
        normals *= -np.sign(np.sum(normals * points, axis=-1, keepdims=True))
        limit = np.cos(np.radians(50.0))
        expected = np.zeros(points.shape[:2], dtype=bool)
        for n_p, n_q, p, q, head, tail in (
            (normals[:-1], normals[1:], points[:-1], points[1:], np.s_[:-1], np.s_[1:]),
            (normals[:, :-1], normals[:, 1:], points[:, :-1], points[:, 1:], np.s_[:, :-1], np.s_[:, 1:]),
        ):
            folded = (np.sum(n_p * n_q, axis=-1) < limit) & (np.sum((n_p - n_q) * (p - q), axis=-1) < 0)
            expected[head] |= folded
            expected[tail] |= folded
    found = concave_creases(points, 50.0)
    assert found.any() and np.array_equal(found, expected)


def test_with_piece_edges_the_across_offset_is_measured_on_the_grasps_own_piece() -> None:
    """``CheckConfig.piece_edges``: through the middle of the shorter of two touching boxes, closing along its 5 cm
    side, the blob reaches across the closing axis over both boxes, so the grasp reads about half-way to the blob's
    end; measured on its own piece's points it reads near the middle."""
    from app.core.detector import object_pieces
    from app.core.grasp_checks import CheckConfig, GraspChecker
    from app.core.strip_profile import ObjectShape

    frame, truth = box_scene(PAIR)
    joined = find_foreground(frame)
    pieces = object_pieces(joined, frame)
    rows, cols = np.nonzero(truth == 2)
    grasp = np.array([[cols.mean(), rows.mean(), np.pi / 2, 60.0, 15.0]])
    gripper = Gripper.preset("rethink_electric")
    shape = ObjectShape.of(joined.mask)
    whole = GraspChecker(frame, shape, joined.objects, gripper, pieces=pieces).check(grasp).checks[0]
    config = CheckConfig(piece_edges=True)
    own = GraspChecker(frame, shape, joined.objects, gripper, config, pieces).check(grasp).checks[0]
    assert whole.across_offset_fraction is not None and whole.across_offset_fraction > 0.3
    assert own.across_offset_fraction is not None and own.across_offset_fraction < 0.15
    assert own.centre_offset_m == whole.centre_offset_m and own.width_m == whole.width_m


def test_with_piece_profiles_a_grasp_stays_on_its_own_piece_and_meets_the_taller_neighbour() -> None:
    """``CheckConfig.piece_profiles``: closing along the pair (x) through the middle of the shorter box, the blob's
    run spans both boxes and its top is the taller one's, so the blob's checks move the grasp onto the taller box and
    pass it; sampled on its own piece, the grasp stays on the shorter box, and a finger going down between the two
    meets the taller one: vetoed. Closing across the pair (y), both read the same."""
    from app.core.detector import object_pieces
    from app.core.grasp_checks import CheckConfig, GraspChecker
    from app.core.strip_profile import ObjectShape

    frame, truth = box_scene(PAIR)
    joined = find_foreground(frame)
    pieces = object_pieces(joined, frame)
    gripper = Gripper.preset("rethink_electric")
    shape = ObjectShape.of(joined.mask)
    centres = {box: np.nonzero(truth == box)[1].mean() for box in (1, 2)}  # the boxes' middle columns
    rows, cols = np.nonzero(truth == 2)
    along, across = (np.array([[cols.mean(), rows.mean(), angle, 60.0, 15.0]]) for angle in (0.0, np.pi / 2))
    checkers = [
        GraspChecker(frame, shape, joined.objects, gripper, CheckConfig(piece_profiles=on), pieces) for on in (0, 1)
    ]
    blob, own = (checker.check(along).checks[0] for checker in checkers)
    assert abs(blob.recentred[0] - centres[1]) < 2 and blob.vetoed is None  # moved onto the taller box
    assert abs(own.recentred[0] - centres[2]) < 2
    assert own.clearance_m is not None and own.clearance_m < 0 and own.vetoed is not None
    assert own.vetoed.startswith("a finger meets")
    assert own.width_m == pytest.approx(0.04, abs=0.003)  # the shorter box's own 4 cm
    assert checkers[0].check(across).checks == checkers[1].check(across).checks
