"""The detector's use of the geometric checks: every returned grasp carries its checks and its re-centred rectangle,
a vetoed candidate gives its place to the next one ranked, and a frame whose every candidate is vetoed says so."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.core import detector as detector_module
from app.core.detector import GraspDetector
from app.core.grasp_checks import GraspChecker, GraspChecks
from app.core.gripper import Gripper
from app.core.rectangles import GraspRectangle
from tests.factories import make_grasp_model
from tests.scene_geometry import Box, box_scene

RETHINK = Gripper.preset("rethink_electric")


@pytest.fixture(scope="module")
def scene():
    return box_scene([Box((0.0, 0.0), (0.05, 0.12), 0.06)])[0]


@pytest.fixture(scope="module")
def detector() -> GraspDetector:
    return GraspDetector(make_grasp_model(3, n_trees=8))


def test_every_grasp_carries_its_checks_and_recentred_rectangle(detector, scene) -> None:
    detection = detector.detect(scene, top_k=4, gripper=RETHINK)
    assert detection.objects[0].checks_approach == "support_normal" and not detection.objects[0].all_vetoed
    for grasp in detection.grasps:
        assert grasp.check is not None and grasp.check.vetoed is None
        assert isinstance(grasp.recentred, GraspRectangle) and grasp.executed is grasp.recentred
        assert grasp.recentred.angle == pytest.approx(grasp.rectangle.angle)
        assert grasp.check.width_m is not None and grasp.check.width_m < RETHINK.max_opening_m


def test_a_vetoed_candidate_gives_its_place_to_the_next_one(detector, scene, monkeypatch) -> None:
    plain = detector.detect(scene, top_k=3, gripper=RETHINK)
    first = plain.grasps[0].rectangle.as_array()

    class VetoingTheFirst(GraspChecker):
        def check(self, params: np.ndarray) -> GraspChecks:
            found = super().check(params)
            vetoed = [
                dataclasses.replace(c, vetoed="a test's veto") if np.allclose(row, first) else c
                for c, row in zip(found.checks, params, strict=True)
            ]
            return GraspChecks(vetoed, found.skipped, found.approach)

    monkeypatch.setattr(detector_module, "GraspChecker", VetoingTheFirst)
    vetoed = detector.detect(scene, top_k=3, gripper=RETHINK)
    before = [g.rectangle for g in plain.grasps]
    assert [g.rectangle for g in vetoed.grasps[:2]] == before[1:]  # the vetoed one left, the next moved up
    assert len(vetoed.grasps) == 3 and vetoed.grasps[-1].rectangle not in before  # and one more was taken


def test_when_every_candidate_is_vetoed_the_best_come_back_saying_why(detector, scene) -> None:
    tiny = Gripper(max_opening_m=0.012, plate_width_m=0.004, finger_depth_m=0.02)  # opens 1.2 cm; the box is 5
    detection = detector.detect(scene, top_k=3, gripper=tiny)
    assert detection.objects[0].all_vetoed
    assert all(g.check is not None and g.check.vetoed for g in detection.grasps)


def test_an_object_with_an_executable_grasp_comes_before_one_whose_every_candidate_was_vetoed(
    detector, monkeypatch
) -> None:
    two = box_scene([Box((-0.08, 0.0), (0.05, 0.12), 0.06), Box((0.08, 0.0), (0.04, 0.10), 0.05)])[0]
    plain = detector.detect(two, top_k=3, gripper=RETHINK, max_objects=2)
    assert len(plain.objects) == 2
    x, y = (round(v) for v in plain.grasps[0].rectangle.as_array()[:2])

    class VetoingTheWinner(GraspChecker):
        def check(self, params: np.ndarray) -> GraspChecks:
            found = super().check(params)
            if not self.shape.mask[y, x]:
                return found
            vetoed = [dataclasses.replace(c, vetoed="a test's veto") for c in found.checks]
            return GraspChecks(vetoed, found.skipped, found.approach)

    monkeypatch.setattr(detector_module, "GraspChecker", VetoingTheWinner)
    detection = detector.detect(two, top_k=3, gripper=RETHINK, max_objects=2)
    assert [found.all_vetoed for found in detection.objects].count(True) == 1
    assert all(g.check is not None and g.check.vetoed is None for g in detection.grasps)
    assert detection.grasps[0].rectangle != plain.grasps[0].rectangle


def test_a_model_with_a_second_stage_ranks_by_it(scene) -> None:
    """The learnt second stage (off by default in training) replaces the blend as the ranking score; the config's
    ``geometric_ranking=False`` ranks by the blend as models without one do."""
    from app.core.detection import ranking_probability
    from app.core.detector import DetectorConfig
    from app.core.geometric_ranking import GeometricRanker
    from app.core.strip_profile import FEATURE_NAMES

    model = make_grasp_model(5, n_trees=8)
    weights = np.zeros(1 + len(FEATURE_NAMES))
    weights[1 + FEATURE_NAMES.index("offset_major")] = -8.0  # a stage that wants grasps through the middle
    model.geometric_ranker = GeometricRanker(weights=weights, bias=2.0)
    ranked = GraspDetector(model).detect(scene, top_k=4)
    plain = GraspDetector(model, DetectorConfig(geometric_ranking=False)).detect(scene, top_k=4)
    for grasp in plain.grasps:
        blend = ranking_probability(np.array([grasp.forest_probability]), np.array([grasp.first_step_score]), 0.075)
        assert grasp.ranking_score == pytest.approx(float(blend[0]))
    scores = [g.ranking_score for g in ranked.grasps]
    assert scores == sorted(scores, reverse=True)
    assert [g.ranking_score for g in ranked.grasps] != [g.ranking_score for g in plain.grasps]
    assert all(0 < s < 1 for s in scores)


def test_squaring_to_the_outline_changes_only_the_rectangles_to_execute_and_their_checks(scene) -> None:
    """``square_to_outline`` (off by default): the ranked rectangles and their probabilities stay (this model has
    no execution stage to re-order them); a squared grasp's executed rectangle is its ranked one turned by
    ``squared_turn_deg``, and nothing vetoes it; every other grasp is as it was."""
    from app.core.detector import DetectorConfig
    from app.core.rectangles import angle_difference

    model = make_grasp_model(3, n_trees=8)
    assert model.execution_ranker is None and DetectorConfig().square_to_outline is False
    plain = GraspDetector(model).detect(scene, top_k=8, gripper=RETHINK)
    squaring = GraspDetector(model, DetectorConfig(square_to_outline=True)).detect(scene, top_k=8, gripper=RETHINK)
    assert [g.rectangle for g in squaring.grasps] == [g.rectangle for g in plain.grasps]
    assert [g.probability for g in squaring.grasps] == [g.probability for g in plain.grasps]
    assert all(g.check is not None and g.check.squared_turn_deg is None for g in plain.grasps)
    squared = 0
    for before, after in zip(plain.grasps, squaring.grasps, strict=True):
        assert after.check is not None and before.check is not None
        if after.check.squared_turn_deg is None:
            assert after.check == before.check and after.executed == before.executed
            continue
        squared += 1
        assert after.check.vetoed is None and after.check.antipodal_deg is not None
        assert before.check.antipodal_deg is not None and after.check.antipodal_deg < before.check.antipodal_deg
        turned = after.executed.angle - before.rectangle.angle
        assert abs(angle_difference(turned, np.radians(after.check.squared_turn_deg))) < 1e-6
    assert squared > 0
