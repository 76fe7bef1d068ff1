"""The answer re-ranker (app/core/answer_ranking.py): its rows, its file, the first distinct answers, and the
detector answering the best scored of them only with a gripper and an execution stage."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import astuple

import numpy as np
import pytest

from app.core.answer_ranking import FEATURE_NAMES, AnswerRanker, answer_features
from app.core.detector import DetectorConfig, GraspDetector
from app.core.execution_ranking import FEATURE_NAMES as STAGE_FEATURES
from app.core.execution_ranking import ExecutionRanker
from app.core.grasp_checks import GraspCheck
from app.core.gripper import Gripper
from tests.factories import make_grasp_model
from tests.scene_geometry import Box, box_scene

RETHINK = Gripper.preset("rethink_electric")
WIDTH = FEATURE_NAMES.index("width_m")


def _ranker(feature: str = "width_m", weight: float = 3.0, answers: int = 5) -> AnswerRanker:
    """A re-ranker that reads one feature alone, ``weight`` per unit of its scale."""
    weights = np.zeros(len(FEATURE_NAMES))
    weights[FEATURE_NAMES.index(feature)] = weight
    scales = np.ones(len(FEATURE_NAMES))
    scales[FEATURE_NAMES.index(feature)] = 0.01
    return AnswerRanker(weights=weights, bias=0.0, means=np.zeros(len(FEATURE_NAMES)), scales=scales, answers=answers)


def _centring_stage() -> ExecutionRanker:
    weights = np.zeros(len(STAGE_FEATURES))
    weights[STAGE_FEATURES.index("centre_offset_m")] = -4.0
    scales = np.ones(len(STAGE_FEATURES))
    scales[STAGE_FEATURES.index("centre_offset_m")] = 0.01
    return ExecutionRanker(weights=weights, bias=2.0, means=np.zeros(len(STAGE_FEATURES)), scales=scales)


@pytest.fixture(scope="module")
def scene():
    return box_scene([Box((0.0, 0.0), (0.05, 0.12), 0.06)])[0]


@pytest.fixture(scope="module")
def staged_model():
    return dataclasses.replace(make_grasp_model(5, n_trees=8), execution_ranker=_centring_stage())


def test_rows_read_checks_and_the_api_objects_alike() -> None:
    check = GraspCheck(
        clearance_m=0.2,  # clipped at 5 cm, as the execution stage clips it
        neighbour_clearance_m=None,
        width_m=0.04,
        antipodal_deg=12.0,
        centre_offset_m=0.003,
        vetoed=None,
        recentred=(0.0, 0.0, 0.0, 1.0, 1.0),
        edge_margin_m=None,
        across_offset_fraction=0.25,
    )
    row = answer_features((0.8, 0.6, 0.7), check)
    as_api = answer_features((0.8, 0.6, 0.7), {f.name: getattr(check, f.name) for f in dataclasses.fields(check)})
    np.testing.assert_array_equal(np.array(row), np.array(as_api))
    assert row[:3] == [0.8, 0.6, 0.7] and row[WIDTH] == 0.04
    assert row[FEATURE_NAMES.index("clearance_m")] == pytest.approx(0.05)
    assert np.isnan(row[FEATURE_NAMES.index("edge_margin_m")])
    assert np.isnan(row[FEATURE_NAMES.index("finger_volume_clearance_m")])  # never measured here
    assert np.isnan(answer_features((None, 0.5, 0.5), None)).sum() == 1 + len(FEATURE_NAMES) - 3


def test_a_missing_feature_reads_as_its_mean() -> None:
    ranker = _ranker()
    row = np.array(answer_features((0.5, 0.5, 0.5), None))
    at_mean = row.copy()
    at_mean[np.isnan(at_mean)] = 0.0
    assert ranker.probability(row[None]) == pytest.approx(ranker.probability(at_mean[None]))
    assert ranker.probability(row[None])[0] == pytest.approx(0.5)


def test_a_file_must_name_the_features_it_was_fitted_on(tmp_path) -> None:
    ranker = _ranker()
    body = {
        "features": list(FEATURE_NAMES),
        "weights": ranker.weights.tolist(),
        "means": ranker.means.tolist(),
        "scales": ranker.scales.tolist(),
        "bias": 0.5,
        "answers": 4,
    }
    path = tmp_path / "reranker.json"
    path.write_text(json.dumps(body))
    loaded = AnswerRanker.load(path)
    assert loaded.answers == 4 and loaded.bias == 0.5
    np.testing.assert_array_equal(loaded.weights, ranker.weights)
    path.write_text(json.dumps({**body, "features": list(FEATURE_NAMES[::-1])}))
    with pytest.raises(ValueError, match=r"reranker\.json"):
        AnswerRanker.load(path)
    with pytest.raises(ValueError, match="cannot read"):
        AnswerRanker.load(tmp_path / "absent.json")
    with pytest.raises(ValueError, match="scales"):
        dataclasses.replace(ranker, scales=np.zeros(len(FEATURE_NAMES)))
    with pytest.raises(ValueError, match="at least 2"):
        dataclasses.replace(ranker, answers=1)


def test_with_a_gripper_the_best_scored_of_the_first_answers_comes_first(scene, staged_model) -> None:
    ranker = _ranker(weight=-3.0)  # the narrowest first
    plain = GraspDetector(staged_model)
    # What a robot asking five times with exclude gets, one answer after another, scored by the re-ranker.
    asked: list = []
    for _ in range(ranker.answers):
        tried = np.array([astuple(g.rectangle) for g in asked]) if asked else None
        asked.append(plain.detect(scene, top_k=1, gripper=RETHINK, exclude=tried).best)
    widths = [g.check.width_m for g in asked]
    assert int(np.argmin(widths)) != 0  # (the scene asks the re-ranker for a change)
    reranked = GraspDetector(staged_model, DetectorConfig(answer_ranker=ranker)).detect(scene, top_k=3, gripper=RETHINK)
    answers = reranked.objects[0].answers
    assert [g.rectangle for g in answers] == [g.rectangle for g in asked]  # the same answers, in one request
    assert [g.execution_probability for g in answers] == pytest.approx([g.execution_probability for g in asked])
    assert reranked.best.rectangle == asked[int(np.argmin(widths))].rectangle
    assert len(reranked.grasps) == 3
    scored = [g.answer_probability for g in reranked.grasps if g.answer_probability is not None]
    assert scored and scored == sorted(scored, reverse=True)
    assert reranked.grasps[0].answer_probability is not None
    assert reranked.best.execution_probability is not None  # the stage's own estimate stays beside it


def test_without_a_gripper_an_execution_stage_or_answers_above_its_floor_the_answer_is_unchanged(
    scene, staged_model
) -> None:
    above_all = dataclasses.replace(_ranker(), min_probability=1.0)  # (no answer was fitted on: none re-ordered)
    for model, gripper, ranker in (
        (staged_model, None, _ranker()),
        (make_grasp_model(5, n_trees=8), RETHINK, _ranker()),
        (staged_model, RETHINK, above_all),
    ):
        plain = GraspDetector(model).detect(scene, top_k=3, gripper=gripper)
        reranked = GraspDetector(model, DetectorConfig(answer_ranker=ranker)).detect(scene, top_k=3, gripper=gripper)
        assert [g.rectangle for g in reranked.grasps] == [g.rectangle for g in plain.grasps]
        assert all(g.answer_probability is None for g in reranked.grasps)
