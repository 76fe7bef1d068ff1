"""The execution stage (app/core/execution_ranking.py): its features from the checks, its fit, and the detector
re-ordering the best executable candidates by it only when the checks have metres."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.core.detector import DetectorConfig, GraspDetector
from app.core.execution_ranking import (
    FEATURE_NAMES,
    FEATURES_BEFORE_EDGE_MARGIN,
    ExecutionRanker,
    execution_features,
    fit_execution_ranker,
)
from app.core.grasp_checks import GraspCheck
from app.core.gripper import Gripper
from tests.factories import make_grasp_model
from tests.scene_geometry import Box, box_scene

RETHINK = Gripper.preset("rethink_electric")
OFFSET = FEATURE_NAMES.index("centre_offset_m")


def _check(**values: float | None) -> GraspCheck:
    base = {
        "clearance_m": 0.01,
        "neighbour_clearance_m": None,
        "width_m": 0.04,
        "antipodal_deg": 10.0,
        "centre_offset_m": 0.005,
        "edge_margin_m": 0.01,
        "across_offset_fraction": 0.3,
        "vetoed": None,
        "recentred": (0.0, 0.0, 0.0, 1.0, 1.0),
    }
    return GraspCheck(**{**base, **values})  # type: ignore[arg-type]


def test_features_read_checks_and_the_api_objects_alike() -> None:
    check = _check(width_m=0.0395, clearance_m=0.2, antipodal_deg=None)
    as_object = execution_features([0.5], [check], RETHINK.max_opening_m)
    as_json = execution_features(
        [0.5],
        [
            {
                "width_m": 0.0395,
                "clearance_m": 0.2,
                "antipodal_deg": None,
                "centre_offset_m": 0.005,
                "edge_margin_m": 0.01,
                "across_offset_fraction": 0.3,
            }
        ],
        0.079,
    )
    np.testing.assert_array_equal(np.isnan(as_object), np.isnan(as_json))
    np.testing.assert_allclose(np.nan_to_num(as_object), np.nan_to_num(as_json))
    row = dict(zip(FEATURE_NAMES, as_object[0], strict=True))
    assert row["ranking_log_odds"] == pytest.approx(0.0)
    assert row["width_fraction"] == pytest.approx(0.5)
    assert row["clearance_m"] == pytest.approx(0.05)  # clipped
    assert np.isnan(row["antipodal_deg"]) and row["edge_margin_m"] == pytest.approx(0.01)
    assert row["across_offset_fraction"] == pytest.approx(0.3)
    unmeasured = execution_features([0.5], [{"width_m": 0.04}], 0.079)[0]
    assert np.isnan(unmeasured[FEATURE_NAMES.index("across_offset_fraction")])
    with pytest.raises(ValueError, match="2 ranking scores for 1 checks"):
        execution_features([0.5, 0.4], [check], 0.079)


def _trials(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Candidates whose lift depends on the centre offset alone (a 1 cm offset halves the odds many times)."""
    rng = np.random.default_rng(seed)
    scores = rng.uniform(0.3, 0.9, n)
    offsets = rng.uniform(0.0, 0.03, n)
    checks = [
        _check(centre_offset_m=float(o), width_m=float(w))
        for o, w in zip(offsets, rng.uniform(0.01, 0.07, n), strict=True)
    ]
    lifted = rng.random(n) < 1.0 / (1.0 + np.exp(-(3.0 - 300.0 * offsets)))
    return execution_features(scores, checks, RETHINK.max_opening_m), lifted


def test_the_fit_learns_that_off_centre_grasps_fail() -> None:
    features, lifted = _trials(600, 0)
    ranker = fit_execution_ranker(features, lifted)
    assert ranker.weights[OFFSET] < -1.0  # per standard deviation of the offset
    assert abs(ranker.weights[OFFSET]) == max(abs(ranker.weights))
    centred, off = features[:1].copy(), features[:1].copy()
    centred[0, OFFSET], off[0, OFFSET] = 0.0, 0.025
    assert ranker.probability(centred)[0] > 0.8 > 0.3 > ranker.probability(off)[0]


def test_a_missing_check_reads_as_its_mean() -> None:
    ranker = fit_execution_ranker(*_trials(300, 1))
    row = ranker.means.copy()[None, :]
    missing = row.copy()
    missing[0, OFFSET] = np.nan
    assert ranker.probability(missing)[0] == pytest.approx(ranker.probability(row)[0])


def test_the_fit_refuses_what_it_cannot_learn_from() -> None:
    features, lifted = _trials(50, 2)
    with pytest.raises(ValueError, match="lifted and failed"):
        fit_execution_ranker(features, np.ones(50, dtype=bool))
    never = features.copy()
    never[:, OFFSET] = np.nan
    with pytest.raises(ValueError, match="never measured centre_offset_m"):
        fit_execution_ranker(never, lifted)
    size = len(FEATURE_NAMES)
    with pytest.raises(ValueError, match=f"must be {size} finite numbers"):
        ExecutionRanker(weights=np.zeros(size - 1), bias=0.0, means=np.zeros(size), scales=np.ones(size))
    with pytest.raises(ValueError, match="scales must be positive"):
        ExecutionRanker(weights=np.zeros(size), bias=0.0, means=np.zeros(size), scales=np.zeros(size))
    for names in (("clearance_m", "ranking_log_odds"), ("ranking_log_odds", "grip_force_n"), ()):
        k = len(names)
        with pytest.raises(ValueError, match="cannot read"):
            ExecutionRanker(weights=np.zeros(k), bias=0.0, means=np.zeros(k), scales=np.ones(k), feature_names=names)


def test_a_stage_fitted_before_a_check_existed_reads_its_own_features_alone() -> None:
    """v0009's stage has neither ``edge_margin_m`` nor ``across_offset_fraction``: it reads the five columns it was
    fitted on, whatever the others hold."""
    features, lifted = _trials(300, 3)
    earlier = fit_execution_ranker(features, lifted, names=FEATURES_BEFORE_EDGE_MARGIN)
    assert earlier.feature_names == FEATURES_BEFORE_EDGE_MARGIN and earlier.weights.shape == (5,)
    other = features.copy()
    other[:, FEATURE_NAMES.index("edge_margin_m")] = -0.02
    other[:, FEATURE_NAMES.index("across_offset_fraction")] = 0.9
    np.testing.assert_array_equal(earlier.probability(features), earlier.probability(other))
    # Bit for bit what a stage of those five alone computes on rows of those five (v0009's fingerprint and answers).
    rows = np.ascontiguousarray(features[:, : len(FEATURES_BEFORE_EDGE_MARGIN)])
    z = ((rows - earlier.means) / earlier.scales) @ earlier.weights + earlier.bias
    np.testing.assert_array_equal(earlier.probability(features), 1.0 / (1.0 + np.exp(-z)))
    assert fit_execution_ranker(features, lifted).feature_names == FEATURE_NAMES


def _centring_stage() -> ExecutionRanker:
    """A stage that wants grasps through the object's middle: −4 per centimetre of offset."""
    weights = np.zeros(len(FEATURE_NAMES))
    weights[OFFSET] = -4.0
    scales = np.ones(len(FEATURE_NAMES))
    scales[OFFSET] = 0.01
    return ExecutionRanker(weights=weights, bias=2.0, means=np.zeros(len(FEATURE_NAMES)), scales=scales)


def test_the_stage_enters_the_fingerprint() -> None:
    model = make_grasp_model(3, n_trees=4)
    before = model.fingerprint()
    staged = dataclasses.replace(model, execution_ranker=_centring_stage())
    assert staged.fingerprint() != before and model.fingerprint() == before


@pytest.fixture(scope="module")
def scene():
    return box_scene([Box((0.0, 0.0), (0.05, 0.12), 0.06)])[0]


def test_with_a_gripper_and_metres_the_stage_orders_the_grasps(scene) -> None:
    model = make_grasp_model(5, n_trees=8)
    plain = GraspDetector(model).detect(scene, top_k=5, gripper=RETHINK)
    assert all(g.execution_probability is None for g in plain.grasps)

    staged = GraspDetector(dataclasses.replace(model, execution_ranker=_centring_stage()))
    detection = staged.detect(scene, top_k=5, gripper=RETHINK)
    lifted = [g.execution_probability for g in detection.grasps]
    assert all(p is not None and 0.0 <= p <= 1.0 for p in lifted)
    assert lifted == sorted(lifted, reverse=True)
    offsets = [g.check.centre_offset_m for g in detection.grasps]
    assert offsets == sorted(offsets)  # the stage reads only the offset: most central first
    # It chose from a wider pool than the forest's top five: its best is at least as central as theirs.
    assert offsets[0] <= min(g.check.centre_offset_m for g in plain.grasps) + 1e-9
    for grasp in detection.grasps:  # probability stays the ranking score's (this model has no calibration)
        assert staged.calibration is None and grasp.probability == pytest.approx(grasp.ranking_score)


def test_without_a_gripper_or_when_turned_off_the_forest_ranks(scene) -> None:
    model = dataclasses.replace(make_grasp_model(5, n_trees=8), execution_ranker=_centring_stage())
    no_gripper = GraspDetector(model).detect(scene, top_k=3)
    off = GraspDetector(model, DetectorConfig(execution_ranking=False)).detect(scene, top_k=3, gripper=RETHINK)
    for detection in (no_gripper, off):
        assert all(g.execution_probability is None for g in detection.grasps)
        scores = [g.ranking_score for g in detection.grasps]
        assert scores == sorted(scores, reverse=True)
