"""The execution stage's data (app/training/execution_trials.py): a spread collection's records read back as the
stage's features and outcomes, the stage fitted on them into a published model, and folders that are not such
trials refused by name."""

from __future__ import annotations

import json
from pathlib import Path

import httpx
import numpy as np
import pytest

from app.core.execution_ranking import FEATURE_NAMES, FEATURES_BEFORE_EDGE_MARGIN, ExecutionRanker
from app.errors import DatasetError
from app.training.execution_trials import fit_from_trials, read_execution_trials
from clients.baxter_sim.collect import collect
from clients.grasp_client import GraspClient, RetryPolicy
from tests.clients.test_collect import RECTANGLES, BlockScene, answer

#: What the service said of each test rectangle: the one beside the block is 4 cm off its centre.
CHECKS = [
    {"clearance_m": 0.012, "width_m": 0.04, "antipodal_deg": 5.0, "centre_offset_m": 0.002},
    {"clearance_m": 0.012, "width_m": 0.04, "antipodal_deg": 6.0, "centre_offset_m": 0.003},
    {"clearance_m": 0.010, "width_m": 0.045, "antipodal_deg": None, "centre_offset_m": 0.004},
    {"clearance_m": 0.030, "width_m": 0.01, "antipodal_deg": 40.0, "centre_offset_m": 0.040},
]


def _service() -> GraspClient:
    body = answer()
    body["grasps"] = [
        {**r, "ranking_score": r["probability"], "checks": c} for r, c in zip(RECTANGLES, CHECKS, strict=True)
    ]
    http = httpx.Client(transport=httpx.MockTransport(lambda request: httpx.Response(200, json=body)))
    return GraspClient("http://grasp.test", http=http, retry=RetryPolicy(attempts=1), sleep=lambda _: None)


@pytest.fixture
def trials_dir(tmp_path: Path) -> Path:
    provenance = {"gripper": "rethink_electric", "service": {"model_fingerprint": "abc"}}
    collect(BlockScene(), _service(), list(range(2000, 2010)), tmp_path, tries=3, provenance=provenance, pick="spread")
    return tmp_path


def test_a_spread_collection_reads_back_as_the_stages_data(trials_dir: Path) -> None:
    assert json.loads((trials_dir / "dataset.json").read_text())["execution_trials"] is True
    trials = read_execution_trials(trials_dir)
    assert trials.features.shape == (30, len(FEATURE_NAMES)) and trials.skipped == {}
    # Recorded before the plates' edge margin and the across-offset fraction existed: not measured, unless computed
    # from each record's frame.
    later = [FEATURE_NAMES.index("edge_margin_m"), FEATURE_NAMES.index("across_offset_fraction")]
    assert trials.rechecked == 0 and np.isnan(trials.features[:, later]).all()
    rechecked = read_execution_trials(trials_dir, recheck=True)
    assert rechecked.rechecked == 30 and all(np.isfinite(rechecked.features[:, k]).any() for k in later)
    np.testing.assert_array_equal(np.delete(rechecked.features, later, 1), np.delete(trials.features, later, 1))
    assert sorted(set(trials.seeds.tolist())) == list(range(2000, 2010)) and trials.model_fingerprint == "abc"
    offsets = trials.features[:, FEATURE_NAMES.index("centre_offset_m")]
    # The block scene lifts what is over the block: every trial 4 cm off (beside it) missed, the rest lifted.
    np.testing.assert_array_equal(trials.lifted, offsets < 0.01)
    assert np.isnan(trials.features[:, FEATURE_NAMES.index("antipodal_deg")]).sum() == 10  # rectangle 2's


def test_the_stage_fitted_on_them_prefers_the_centred_grasps(trials_dir: Path) -> None:
    ranker, evidence = fit_from_trials([trials_dir], model_fingerprint="abc")
    assert evidence["trials"] == 30 and evidence["lifted"] == 20 and evidence["seeds"] == 10
    assert evidence["trials_model_matches"] is True
    assert evidence["cv_auc_by_seed"]["stage"] is not None and evidence["cv_auc_by_seed"]["stage"] > 0.9
    trials = read_execution_trials(trials_dir)
    p = ranker.probability(trials.features)
    assert p[trials.lifted].min() > p[~trials.lifted].max()
    assert fit_from_trials([trials_dir], model_fingerprint="other")[1]["trials_model_matches"] is False


def test_trials_sent_with_a_grippers_json_are_read_over_its_own_opening(tmp_path: Path) -> None:
    """``collect --gripper '{…}'``: ``width_fraction`` is the width over that gripper's widest opening, and a
    record of a gripper that is neither a preset nor its sizes is refused by name."""
    sim = '{"max_opening_m": 0.0596, "plate_width_m": 0.008, "finger_depth_m": 0.075, "min_opening_m": 0.0134}'
    provenance = {"gripper": sim, "service": {"model_fingerprint": "abc"}}
    collect(
        BlockScene(), _service(), [2000, 2001], tmp_path, tries=2, provenance=provenance, pick="spread", gripper=sim
    )
    fraction = read_execution_trials(tmp_path).features[:, FEATURE_NAMES.index("width_fraction")]
    widths = {c["width_m"] for c in CHECKS}
    assert fraction.size == 4 and all(min(abs(f * 0.0596 - w) for w in widths) < 1e-9 for f in fraction)
    description = json.loads((tmp_path / "dataset.json").read_text())
    (tmp_path / "dataset.json").write_text(json.dumps({**description, "gripper": '{"max_opening_m": "wide"}'}))
    with pytest.raises(DatasetError, match="gripper"):
        read_execution_trials(tmp_path)


def test_a_folder_of_best_tries_or_of_no_trials_is_refused(tmp_path: Path, trials_dir: Path) -> None:
    best = tmp_path / "best"
    collect(BlockScene(), _service(), [2000], best, tries=2, provenance={})
    with pytest.raises(DatasetError, match="not execution trials"):
        read_execution_trials(best)
    with pytest.raises(DatasetError, match="not a trials folder"):
        read_execution_trials(tmp_path / "missing")
    (trials_dir / "pcd2003.json").write_text("{not json")
    with pytest.raises(DatasetError, match=r"pcd2003\.json: unreadable trial record"):
        read_execution_trials(trials_dir)


def test_the_training_job_fits_the_stage_into_the_published_model(tmp_path: Path, trials_dir: Path) -> None:
    from app.datasets.synthetic import write_cornell_folder
    from app.store import ModelStore
    from app.training.__main__ import main
    from tests.factories import make_scene

    write_cornell_folder([make_scene(seed=90 + k) for k in range(4)], tmp_path / "data")
    config = tmp_path / "small.json"
    config.write_text(json.dumps({"forest": {"n_estimators": 8}, "n_jobs": 1, "ranking_folds": 2}))
    argv = ["--dataset", str(tmp_path / "data"), "--store", str(tmp_path / "store"), "--config", str(config)]
    assert main([*argv, "--no-cv", "--quiet", "--execution-trials", str(trials_dir)]) == 0
    stored = ModelStore(tmp_path / "store").load("grasp-forest")  # through skops's trusted types
    assert stored.model.execution_ranker is not None
    stage = stored.metadata["execution_stage"]
    assert stage["trials"] == 30 and stage["weights_per_sd"]["centre_offset_m"] < 0
    assert stage["trials_model_matches"] is False  # the trials came from another model ("abc")
    assert stored.metadata["model_fingerprint"] == stored.model.fingerprint()
    assert main([*argv, "--no-cv", "--quiet"]) == 0  # the same recipe without the stage: only the stage differs
    plain = ModelStore(tmp_path / "store").load("grasp-forest")
    assert plain.model.execution_ranker is None
    assert plain.metadata["model_fingerprint"] == stage["model_fingerprint_without_stage"]
    assert plain.metadata["model_fingerprint"] != stored.metadata["model_fingerprint"]


def test_trials_the_arm_could_not_reach_say_nothing_of_the_grasp(trials_dir: Path) -> None:
    path = trials_dir / "pcd2004.json"
    record = json.loads(path.read_text())
    record["trials"][0]["cause"] = "unreachable"
    record["trials"][1]["checks"] = None
    path.write_text(json.dumps(record))
    trials = read_execution_trials(trials_dir)
    assert trials.features.shape[0] == 28 and trials.skipped == {"no checks": 1, "unreachable": 1}


def test_a_record_whose_frame_is_gone_cannot_be_rechecked(trials_dir: Path) -> None:
    (trials_dir / "pcd2003r.png").unlink()
    read_execution_trials(trials_dir)  # (the frame is needed only to recheck)
    with pytest.raises(DatasetError, match=r"pcd2003.*frame is needed for edge_margin_m"):
        read_execution_trials(trials_dir, recheck=True)


def test_the_stage_reads_v0009s_five_features_unless_told_more(trials_dir: Path) -> None:
    ranker, evidence = fit_from_trials([trials_dir], model_fingerprint="abc")
    assert ranker.feature_names == FEATURES_BEFORE_EDGE_MARGIN and evidence["rechecked"] == 0
    wider, more = fit_from_trials([trials_dir], model_fingerprint="abc", names=FEATURE_NAMES)
    assert wider.feature_names == FEATURE_NAMES and more["rechecked"] == 30 and more["features"] == list(FEATURE_NAMES)
    with pytest.raises(DatasetError, match="never measured edge_margin_m"):
        fit_from_trials(read_execution_trials(trials_dir), model_fingerprint="abc", names=FEATURE_NAMES)


def test_checks_a_record_holds_are_kept_and_only_the_missing_ones_computed(trials_dir: Path) -> None:
    """A record made after the edge margin existed but before the across-offset fraction did: rechecking fills in
    the fraction from its frame and keeps the margin the service answered."""
    path = trials_dir / "pcd2005.json"
    record = json.loads(path.read_text())
    for trial in record["trials"]:
        trial["checks"]["edge_margin_m"] = 0.0042
    path.write_text(json.dumps(record))
    trials = read_execution_trials(trials_dir, recheck=True)
    rows = trials.seeds == 2005
    np.testing.assert_array_equal(trials.features[rows, FEATURE_NAMES.index("edge_margin_m")], 0.0042)
    fraction = trials.features[rows, FEATURE_NAMES.index("across_offset_fraction")]
    assert np.isfinite(fraction).sum() == 2  # (the try beside the block has no object between its pads)
    for trial in record["trials"]:
        trial["checks"]["across_offset_fraction"] = 0.123
    path.write_text(json.dumps(record))
    again = read_execution_trials(trials_dir, recheck=True)
    assert again.rechecked == trials.rechecked - int(rows.sum())
    np.testing.assert_array_equal(again.features[rows, FEATURE_NAMES.index("across_offset_fraction")], 0.123)


def test_a_stage_of_the_five_and_the_across_offset_fraction_reads_those_six(trials_dir: Path) -> None:
    """``configs/across-offset-stage.json``'s stage: v0009's five features and the fraction, not the edge margin;
    the fraction is computed from each record's frame where the record lacks it."""
    names = (*FEATURES_BEFORE_EDGE_MARGIN, "across_offset_fraction")
    ranker, evidence = fit_from_trials([trials_dir], model_fingerprint="abc", names=names)
    assert ranker.feature_names == names and ranker.weights.shape == (6,) and evidence["rechecked"] == 30
    # (Every try of the block scene lies on the block's middle line: the fraction is constant, and its weight 0.)
    assert ranker.weights[names.index("across_offset_fraction")] == 0.0
    wants_middle = ExecutionRanker(
        weights=np.array([0.0, 0.0, 0.0, 0.0, 0.0, -1.0]), bias=0.0, means=np.zeros(6), scales=np.ones(6),
        feature_names=names,
    )  # fmt: skip
    trials = read_execution_trials(trials_dir, recheck=True)
    moved = np.nan_to_num(trials.features)
    before = wants_middle.probability(moved)
    moved[:, FEATURE_NAMES.index("edge_margin_m")] += 0.05  # a column it does not read
    np.testing.assert_array_equal(wants_middle.probability(moved), before)
    moved[:, FEATURE_NAMES.index("across_offset_fraction")] += 0.5  # the one it weighs
    log_odds = np.log(before / (1 - before)) - 0.5  # half a unit of the fraction, at weight −1 per unit
    np.testing.assert_allclose(wants_middle.probability(moved), 1 / (1 + np.exp(-log_odds)))
