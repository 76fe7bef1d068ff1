from __future__ import annotations

import numpy as np
import pytest

from app.core.detection import Detection, Grasp, ranking_probability, thin
from app.core.detector import DetectorConfig, GraspDetector
from app.core.features.maps import Region, frame_maps
from app.core.features.search_maps import angle_score_maps, score_components
from app.core.foreground import find_foreground
from app.core.metrics import CORNELL_METRIC
from app.core.nudge import NudgeConfig
from app.core.rectangles import GraspRectangle, rectangles_to_array
from app.core.rgbd import RGBDFrame, clean_depth
from app.core.search import SearchConfig, cell_nms, first_step
from app.core.sizes import search_sizes
from app.errors import NoObjectFound
from app.training.train import ForestConfig, TrainingConfig, train_model
from tests.factories import make_scene


@pytest.fixture(scope="module")
def model():
    samples = [make_scene(seed=300 + k, n_objects=1, sample_id=f"t{k}").sample for k in range(8)]
    config = TrainingConfig(forest=ForestConfig(n_estimators=16), n_jobs=1, search_rounds=1)
    return train_model(samples, config)[0]


@pytest.fixture(scope="module")
def held_out():
    return [make_scene(seed=400 + k, n_objects=1, sample_id=f"h{k}").sample for k in range(8)]


def test_cell_nms_keeps_the_best_per_cell_and_angle() -> None:
    params = np.array(
        [
            [10.0, 10.0, 0.0, 30, 10],  # cell (1, 1), angle bin a
            [11.0, 11.0, 0.0, 30, 10],  # same cell and angle: loses to the better one
            [11.0, 11.0, 1.0, 30, 10],  # same cell, other angle: kept
            [40.0, 10.0, 0.0, 30, 10],  # other cell: kept
        ]
    )
    scores = np.array([1.0, 2.0, 0.5, 0.7])
    kept = cell_nms(params, scores, cell_px=6, angle_step_rad=np.radians(15))
    assert kept.tolist() == [1, 3, 2]
    assert cell_nms(np.zeros((0, 5)), np.zeros(0), 6, 0.2).size == 0
    # In groups, each group is thinned on its own: the two rectangles of one cell and angle both win when their
    # groups differ, and the groups come in order, best first within each.
    groups = np.array([1, 0, 1, 1])
    grouped = cell_nms(params, scores, cell_px=6, angle_step_rad=np.radians(15), groups=groups)
    assert grouped.tolist() == [1, 0, 3, 2]


@pytest.mark.parametrize("kwargs", [{"angle_step_deg": 0.0}, {"angle_step_deg": 120.0}, {"stride_px": 0}, {"top_k": 0}])
def test_search_config_is_validated(kwargs: dict) -> None:
    with pytest.raises(ValueError, match="must be"):
        SearchConfig(**kwargs)


def test_search_angles_cover_a_half_turn() -> None:
    angles = np.degrees(SearchConfig(angle_step_deg=20).angles_rad)
    assert len(angles) == 9 and angles.min() >= -90 and angles.max() < 90


def test_first_step_candidates(model, held_out) -> None:
    sample = held_out[0]
    sizes = search_sizes(model.positive_sizes_px)
    foreground = find_foreground(sample.frame, margin_px=40)
    maps = frame_maps(sample.frame, foreground.region)
    config = SearchConfig(top_k=60)
    found = first_step(maps, model.scorer, sizes, foreground.mask, config)
    assert 0 < len(found.scores) <= 60 and found.evaluated >= len(found.scores)
    assert (np.diff(found.scores) <= 1e-12).all()  # best first
    region = foreground.region
    assert (found.params[:, 0] >= region.x0).all() and (found.params[:, 0] < region.x1).all()
    # The integral-image score (on 2 × 2 blocks, box sizes rounded to the block grid) tracks the exact score:
    # the linear scorer's per-pixel strip scores averaged over each rectangle's strips, pixel by pixel.
    exact = _exact_scores(maps, model.scorer, found.params)
    assert np.corrcoef(found.scores, exact)[0, 1] > 0.75
    assert np.abs(found.scores - exact).mean() < 0.5 * exact.std() + 0.2


def test_per_opening_shares_the_candidates_out_among_the_openings(model, held_out) -> None:
    sample = held_out[1]
    sizes = search_sizes(model.positive_sizes_px)
    foreground = find_foreground(sample.frame, margin_px=40)
    maps = frame_maps(sample.frame, foreground.region)
    plain = first_step(maps, model.scorer, sizes, foreground.mask, SearchConfig(top_k=30, per_opening=False))
    shared = first_step(maps, model.scorer, sizes, foreground.mask, SearchConfig(top_k=30, per_opening=True))
    openings = np.unique(sizes[:, 0])
    share = -(-30 // openings.size)
    whole_openings = 3.0 * np.maximum(1, np.rint(openings / 3))
    # The plain search leans on some openings; the shared one gives each opening that fits its share.
    counts = [int((shared.params[:, 3] == o).sum()) for o in whole_openings]
    assert len(shared.scores) == 30 and shared.evaluated == plain.evaluated
    assert (np.diff(shared.scores) <= 0).all()
    assert max(counts) <= share and min(counts) >= 30 - share * (openings.size - 1)
    assert counts != [int((plain.params[:, 3] == o).sum()) for o in whole_openings]
    # It is each opening's own search, cut to its share, merged best first.
    parts = [
        first_step(
            maps, model.scorer, sizes[sizes[:, 0] == o], foreground.mask, SearchConfig(top_k=share, per_opening=False)
        )
        for o in openings
    ]
    merged_params = np.concatenate([part.params for part in parts])
    merged_scores = np.concatenate([part.scores for part in parts])
    order = np.argsort(-merged_scores, kind="stable")[:30]
    np.testing.assert_array_equal(shared.params, merged_params[order])
    np.testing.assert_array_equal(shared.scores, merged_scores[order])


def _exact_scores(maps, scorer, params: np.ndarray) -> np.ndarray:
    components = score_components(maps, scorer.weights)
    h, w = maps.region.shape
    ys, xs = np.mgrid[0:h, 0:w]
    xs, ys = xs + maps.region.x0, ys + maps.region.y0
    out = []
    for x, y, angle, opening, jaw in params:
        per_pixel = angle_score_maps(components, angle)
        along = (xs - x) * np.cos(angle) + (ys - y) * np.sin(angle)
        across = (xs - x) * np.sin(angle) - (ys - y) * np.cos(angle)
        within = np.abs(across) < jaw / 2
        bounds = [(-opening / 2, -opening / 6), (-opening / 6, opening / 6), (opening / 6, opening / 2)]
        strips = [per_pixel[s][within & (along >= lo) & (along < hi)].mean() for s, (lo, hi) in enumerate(bounds)]
        out.append(scorer.bias + sum(strips))
    return np.array(out)


def test_detector_finds_held_out_grasps(model, held_out) -> None:
    detector = GraspDetector(model)
    hits, recall = 0, 0
    for sample in held_out:
        detection = detector.detect(sample.frame, top_k=3)
        assert 1 <= len(detection.grasps) <= 3
        assert detection.used_depth and detection.foreground_source == "background"
        assert set(detection.timings_ms) == {"foreground", "view", "features", "step1", "step2", "checks", "total"}
        truths = rectangles_to_array(sample.positives)
        hits += CORNELL_METRIC.match_matrix(detection.best.rectangle.as_array(), truths).any()
        candidates = detector.candidates(sample.frame)
        recall += CORNELL_METRIC.match_matrix(candidates.params, truths).any()
        again, ranked = detector.detect_with_candidates(sample.frame, top_k=3)
        assert again.grasps == detection.grasps  # the same search, returned once
        np.testing.assert_array_equal(ranked.params, candidates.params)
    # A smoke check of the whole path with a 16-tree model from 8 synthetic scenes: the search nearly always holds
    # a true grasp. On these scenes about half of the candidates match and this small forest's top pick is right
    # on 4 of 8 (measured), so the bar is low; ranking quality is tested on Cornell (tests/api/test_grasp_cornell.py).
    assert recall >= 7 and hits >= 3, (hits, recall)


def test_ranking_blends_the_forest_with_the_first_step() -> None:
    forest = np.array([0.2, 0.7, 0.5])
    log_odds = np.array([3.0, -2.0, 1000.0])  # σ must not overflow on a large score
    assert ranking_probability(forest, log_odds, 0.0) is forest  # the forest's own bits: the thesis's ranking
    blended = ranking_probability(forest, log_odds, 0.25)
    np.testing.assert_allclose(blended, 0.75 * forest + 0.25 / (1 + np.exp(-np.clip(log_odds, -50, 50))))
    np.testing.assert_allclose(
        ranking_probability(forest, log_odds, 1.0), [1 / (1 + np.exp(-3)), 1 / (1 + np.exp(2)), 1]
    )
    for weight in (-0.1, 1.5):
        with pytest.raises(ValueError, match="first_step_weight"):
            DetectorConfig(first_step_weight=weight)


@pytest.mark.parametrize("weight", [None, 0.0, 0.075, 0.5])
def test_grasps_are_ranked_by_the_blended_probability(model, held_out, weight: float | None) -> None:
    detector = GraspDetector(model, DetectorConfig(first_step_weight=weight))
    detection = detector.detect(held_out[2].frame, top_k=5)
    used = model.first_step_weight if weight is None else weight
    for grasp in detection.grasps:
        first_step = 1 / (1 + np.exp(-grasp.first_step_score))
        expected = (1 - used) * grasp.forest_probability + used * first_step
        assert grasp.ranking_score == pytest.approx(expected, abs=1e-12)
        # The model's calibration maps its own blend; another weight's scores are reported as they are.
        calibrated = model.calibration is not None and used == model.first_step_weight
        reported = float(model.calibration(grasp.ranking_score)) if calibrated else grasp.ranking_score
        assert grasp.probability == pytest.approx(reported, abs=1e-12)
    scores = [g.ranking_score for g in detection.grasps]
    assert scores == sorted(scores, reverse=True)
    if used == 0.0:
        assert all(g.ranking_score == g.forest_probability for g in detection.grasps)


def test_nudging_the_best_candidates(model, held_out) -> None:
    plain = GraspDetector(model)
    nudged = GraspDetector(model, DetectorConfig(nudge=NudgeConfig(top=3)))
    assert GraspDetector(model, DetectorConfig(nudge=NudgeConfig(top=0))).config == plain.config
    moved_any = False
    for sample in held_out[:4]:
        before, searched = plain.detect_with_candidates(sample.frame, top_k=5)
        after, ranked = nudged.detect_with_candidates(sample.frame, top_k=5)
        # A nudge replaces its parent only when it scores higher, so the best can only rise.
        assert after.best.ranking_score >= before.best.ranking_score
        assert after.candidates == before.candidates
        used = model.first_step_weight
        for grasp in after.grasps:
            first_step = 1 / (1 + np.exp(-grasp.first_step_score))
            expected = (1 - used) * grasp.forest_probability + used * first_step
            assert grasp.ranking_score == pytest.approx(expected, abs=1e-12)
        scores = [g.ranking_score for g in after.grasps]
        assert scores == sorted(scores, reverse=True)
        # The ranked candidates are the searched ones, at most 3 of them replaced by a nudge.
        assert np.array_equal(ranked.scores, searched.scores)
        replaced = ~np.all(np.isclose(ranked.params, searched.params), axis=1)
        assert replaced.sum() <= 3
        moved_any |= bool(replaced.any())
    assert moved_any, "no candidate was replaced by a nudge on any of the frames"


def test_depth_cues_found_beforehand_change_nothing(model, held_out) -> None:
    detector = GraspDetector(model)
    for sample in held_out[:3]:
        source = sample.frame
        frame = RGBDFrame(rgb=source.rgb, depth_m=source.depth_m, intrinsics=source.intrinsics)
        cues = detector.depth_cues(clean_depth(source.depth_m), source.intrinsics)
        given = detector.detect(frame, top_k=3, depth_cues=cues)
        found = detector.detect(frame, top_k=3)
        assert given.foreground_source == "depth+colour"
        assert [g.rectangle for g in given.grasps] == [g.rectangle for g in found.grasps]
        assert [g.probability for g in given.grasps] == [g.probability for g in found.grasps]


def test_excluded_rectangles_are_never_answered(model, held_out) -> None:
    detector = GraspDetector(model)
    frame = held_out[2].frame
    found = detector.detect(frame, top_k=3)
    assert detector.detect(frame, top_k=3, exclude=np.zeros((0, 5))).grasps == found.grasps  # nothing excluded
    tried = np.array([found.best.rectangle.as_array()])
    again = detector.detect(frame, top_k=3, exclude=tried)
    answered = np.array([g.rectangle.as_array() for g in again.grasps])
    assert not CORNELL_METRIC.match_matrix(answered, tried).any()
    # The next-ranked grasps that are other grasps than the one tried are still answered, in their order.
    others = [
        g.rectangle for g in found.grasps[1:] if not CORNELL_METRIC.match_matrix(g.rectangle.as_array(), tried).any()
    ]
    assert [g.rectangle for g in again.grasps][: len(others)] == others
    # Excluding every candidate the object's search ranked leaves nothing to answer.
    _, candidates = detector.detect_with_candidates(frame, top_k=3)
    assert held_out[2].frame is frame and candidates.params.shape[0] > 3
    with pytest.raises(NoObjectFound, match="excluded"):
        detector.detect(frame, top_k=3, exclude=candidates.params)


def test_a_probability_floor_leaves_out_the_grasps_below_it_and_keeps_the_order_of_the_rest(model, held_out) -> None:
    """``min_probability``: every grasp answered clears it, the grasps that cleared it before keep their order, a
    floor over every candidate leaves nothing (``NoObjectFound``), and a floor outside [0, 1) is refused."""
    detector = GraspDetector(model)
    frame = held_out[2].frame
    found = detector.detect(frame, top_k=5)
    assert detector.detect(frame, top_k=5, min_probability=0.0).grasps == found.grasps
    floor = float(np.median([g.probability for g in found.grasps]))
    floored = detector.detect(frame, top_k=5, min_probability=floor)
    assert floored.grasps and all(g.probability >= floor for g in floored.grasps)
    kept = [g.rectangle for g in found.grasps if g.probability >= floor]
    assert [g.rectangle for g in floored.grasps][: len(kept)] == kept
    with pytest.raises(NoObjectFound, match=r"below min_probability 0\.999"):
        detector.detect(frame, top_k=5, min_probability=0.999)
    for bad in (-0.1, 1.0):
        with pytest.raises(ValueError, match="min_probability must be in"):
            detector.detect(frame, min_probability=bad)


def test_grasps_in_an_avoided_disc_are_answered_only_when_nothing_lies_outside(model, held_out) -> None:
    """``avoid``: a disc around the best grasp's centre leaves every answered grasp centred outside it, in the
    order the ranking gave those; a disc over the whole frame leaves nothing outside, so the answer is the one
    without it, and says so."""
    detector = GraspDetector(model)
    frame = held_out[2].frame
    found = detector.detect(frame, top_k=5)
    assert found.avoid is None
    radius = 6.0
    disc = np.array([[found.best.rectangle.x, found.best.rectangle.y, radius]])
    avoided = detector.detect(frame, top_k=5, avoid=disc)
    assert avoided.avoid == "applied"
    centres = np.array([[g.rectangle.x, g.rectangle.y] for g in avoided.grasps])
    assert (np.hypot(*(centres - disc[0, :2]).T) > radius).all()
    outside = [
        g.rectangle for g in found.grasps if np.hypot(g.rectangle.x - disc[0, 0], g.rectangle.y - disc[0, 1]) > radius
    ]
    assert [g.rectangle for g in avoided.grasps][: len(outside)] == outside
    h, w = frame.shape
    everywhere = detector.detect(frame, top_k=5, avoid=np.array([[w / 2, h / 2, float(np.hypot(h, w))]]))
    assert everywhere.avoid == "dropped"
    assert everywhere.grasps == found.grasps


def test_roi_restricts_the_search(model, held_out) -> None:
    sample = held_out[1]
    ys, xs = np.nonzero(sample.mask)
    roi = Region(int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1)
    detection = GraspDetector(model).detect(sample.frame, roi=roi)
    assert detection.foreground_source == "roi"
    best = detection.best.rectangle
    assert roi.x0 - 1 <= best.x <= roi.x1 + 1 and roi.y0 - 1 <= best.y <= roi.y1 + 1


def test_thinning_drops_near_duplicates() -> None:
    params = np.array([[10.0, 10.0, 0.0, 30, 10], [12.0, 10.0, 0.1, 30, 10], [12.0, 10.0, 1.2, 30, 10]])
    assert thin(params, np.arange(3), distance_px=10, angle_deg=20) == [0, 2]
    assert thin(params, np.arange(3), distance_px=10, angle_deg=20, limit=1) == [0]


def test_detection_is_validated() -> None:
    rect = GraspRectangle(1.0, 1.0, 0.0, 10.0, 5.0)
    common = {"candidates": 1, "evaluated": 1, "region": Region(0, 0, 5, 5), "foreground_source": "mask"}
    common |= {"used_depth": True, "timings_ms": {}}
    with pytest.raises(ValueError, match="at least one"):
        Detection(grasps=(), **common)
    with pytest.raises(ValueError, match="best first"):
        Detection(grasps=(Grasp(rect, 0.2, 0.2, 0.0, 0.2), Grasp(rect, 0.9, 0.9, 0.0, 0.9)), **common)
    with pytest.raises(ValueError, match="probability"):
        Grasp(rect, 1.5, 0.5, 0.0, 0.5)
    with pytest.raises(ValueError, match="forest_probability"):
        Grasp(rect, 0.5, -0.1, 0.0, 0.5)
    with pytest.raises(ValueError, match="ranking_score"):
        Grasp(rect, 0.5, 0.5, 0.0, 1.2)


def test_compiled_grid_scorer_matches_box_sums() -> None:
    """_score_grid against explicit box sums on random integral images: every box inside the region (plane 3) and
    centred on the allowed mask, with the mean strip scores plus the bias."""
    from app.core.search import MIN_INSIDE, _score_grid

    rng = np.random.default_rng(3)
    h, w, stride, bias = 40, 33, 2, -0.7
    planes = rng.normal(size=(h, w, 4))
    planes[..., 3] = 1.0
    planes[5:15, 20:30, 3] = 0.0  # a hole outside the region
    integrals = np.zeros((h + 1, w + 1, 4))
    integrals[1:, 1:] = planes.cumsum(0).cumsum(1)
    allowed = (rng.random((h, w)) > 0.3).astype(np.uint8)
    thirds, jaws = np.array([3, 5]), np.array([7, 4])
    n_max = 2 * h * w
    scores, centres, sizes = np.empty(n_max), np.empty((n_max, 2)), np.empty(n_max, np.int64)
    n = _score_grid(integrals, allowed, thirds, jaws, stride, bias, scores, centres, sizes)
    expected = []
    for k, (third, jaw) in enumerate(zip(thirds, jaws, strict=True)):
        for y0 in range(0, h - 3 * third + 1, stride):
            for x0 in range(0, w - jaw + 1, stride):
                box = planes[y0 : y0 + 3 * third, x0 : x0 + jaw]
                if (
                    not allowed[y0 + (3 * third - 1) // 2, x0 + (jaw - 1) // 2]
                    or box[..., 3].sum() < MIN_INSIDE * box[..., 3].size
                ):
                    continue
                strips = [box[s * third : (s + 1) * third, :, s].mean() for s in range(3)]
                expected.append((bias + sum(strips), x0 + (jaw - 1) / 2, y0 + (3 * third - 1) / 2, k))
    assert n == len(expected) > 10
    got = np.column_stack([scores[:n], centres[:n], sizes[:n]])
    np.testing.assert_allclose(got, np.array(expected), atol=1e-9)


def test_warm_up_runs_a_whole_detection(model) -> None:
    """The warm-up frame must reach the second step (a frame without a foreground would raise NoObjectFound)."""
    assert GraspDetector(model).warm_up() < 60.0
