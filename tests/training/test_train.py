from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from app.core.detector import GraspDetector
from app.core.linear_scorer import ADDITIVE_COLUMNS, StripLinearScorer
from app.core.search import SearchConfig
from app.datasets.synthetic import write_cornell_folder, write_jacquard_folder
from app.errors import ModelStoreError
from app.store import ModelStore
from app.training.__main__ import main
from app.training.cross_validation import cross_validate
from app.training.examples import ExampleConfig
from app.training.labelled_features import training_rows
from app.training.train import (
    ForestConfig,
    TrainingConfig,
    fit_model,
    fit_scorer,
    select_columns,
    selected_per_group,
    train_model,
    training_detector_config,
    training_frames,
)
from tests.factories import make_scene

SMALL = TrainingConfig(feature_set="thesis-v1", forest=ForestConfig(n_estimators=12), cv_folds=3, n_jobs=1)


@pytest.fixture(scope="module")
def rows():
    samples = [make_scene(seed=70 + k, sample_id=f"pcd{100 + k:04d}").sample for k in range(6)]
    return training_rows(samples, seed=0)


def test_fit_model_selects_features_and_scores(rows) -> None:
    model = fit_model(rows, SMALL)
    assert 0 < model.selected_columns.size < 2110
    assert sum(selected_per_group(model).values()) == model.selected_columns.size
    proba = model.probability(rows.features)
    assert proba.shape == (len(rows.labels),)
    # On its own training rows the forest ranks positives above negatives.
    assert proba[rows.labels == 1].mean() > proba[rows.labels == 0].mean() + 0.3
    log_odds = model.scorer.score(rows.features)
    assert log_odds[rows.labels == 1].mean() > log_odds[rows.labels == 0].mean()
    assert model.positive_sizes_px.shape[1] == 2


def test_a_robots_trials_train_the_forest_but_never_set_the_search_sizes(rows) -> None:
    """Rows of trial-labelled images (their rectangles sized by what the service drew) stay out of the sizes."""
    trials = rows.subset(np.arange(len(rows.labels)))
    marked = np.isin(trials.sample_ids, ["pcd0100", "pcd0101"])
    object.__setattr__(trials, "trial_labels", marked)
    labelled = (trials.labels == 1) & (trials.kinds == "labelled") & ~trials.rescaled
    model = fit_model(trials, SMALL)
    np.testing.assert_array_equal(model.positive_sizes_px, trials.params[labelled & ~marked][:, 3:5])
    assert len(model.positive_sizes_px) < int(labelled.sum())  # the marked images had labelled positives
    object.__setattr__(trials, "trial_labels", np.ones(len(rows.labels), bool))
    with pytest.raises(ValueError, match="every positive is a robot's trial"):
        fit_model(trials, SMALL)


def test_synthetic_labels_set_the_sizes_only_when_no_labellers_exist(rows) -> None:
    """A model trained on synthetic frames alone (the sim-to-real study) takes its sizes from their labels; beside
    a labeller's images they never set them (issue #33)."""
    mixed = rows.subset(np.arange(len(rows.labels)))
    synthetic = np.isin(mixed.sample_ids, ["pcd0100", "pcd0101"])
    object.__setattr__(mixed, "trial_labels", synthetic)
    object.__setattr__(mixed, "synthetic", synthetic)
    labelled = (mixed.labels == 1) & (mixed.kinds == "labelled") & ~mixed.rescaled
    np.testing.assert_array_equal(
        fit_model(mixed, SMALL).positive_sizes_px, mixed.params[labelled & ~synthetic][:, 3:5]
    )
    every = np.ones(len(rows.labels), bool)
    object.__setattr__(mixed, "trial_labels", every)
    object.__setattr__(mixed, "synthetic", every)
    np.testing.assert_array_equal(fit_model(mixed, SMALL).positive_sizes_px, mixed.params[labelled][:, 3:5])


def test_without_selection_the_forest_reads_every_feature(rows) -> None:
    config = TrainingConfig(
        feature_set="thesis-v1", forest=ForestConfig(n_estimators=4), select_features=False, n_jobs=1
    )
    assert fit_model(rows, config).selected_columns.size == 2110
    with pytest.raises(ValueError, match="feature set plus-v1 has 2120"):
        fit_model(rows, TrainingConfig(feature_set="plus-v1"))


def test_cross_validation_by_image(rows) -> None:
    report = cross_validate(rows, SMALL, "image")
    assert len(report["per_fold"]) == 3
    assert 0.5 < report["mean"]["roc_auc"] <= 1.0
    assert sum(f["test_rows"] for f in report["per_fold"]) == int((~rows.mirrored).sum())


def test_object_wise_folds_need_object_ids(rows) -> None:
    unnamed = rows.subset(np.arange(len(rows.labels)))
    object.__setattr__(unnamed, "object_ids", np.full(len(rows.labels), ""))
    with pytest.raises(ValueError, match="object id"):
        cross_validate(unnamed, SMALL, "object")


def test_config_from_dict_rejects_unknown_keys() -> None:
    assert TrainingConfig.from_dict({"forest": {"n_estimators": 8}}).forest.n_estimators == 8
    with pytest.raises(TypeError):
        TrainingConfig.from_dict({"trees": 8})


def test_cli_publishes_a_loadable_version(tmp_path: Path) -> None:
    scenes = [make_scene(seed=90 + k) for k in range(5)]
    write_cornell_folder(scenes, tmp_path / "data")
    config = tmp_path / "small.json"
    config.write_text(json.dumps({"forest": {"n_estimators": 8}, "cv_folds": 3, "n_jobs": 1}))
    argv = ["--dataset", str(tmp_path / "data"), "--store", str(tmp_path / "store"), "--config", str(config)]
    assert main([*argv, "--quiet"]) == 0
    stored = ModelStore(tmp_path / "store").load("grasp-forest")
    meta = stored.metadata
    assert len(meta["datasets"]) == 1
    assert meta["datasets"][0]["images"] == 5 and len(meta["datasets"][0]["digest_sha256"]) == 64
    assert meta["config"]["forest"]["n_estimators"] == 8
    assert meta["cross_validation"]["folds"] == 3
    assert len(meta["selected_features"]) == stored.model.selected_columns.size
    assert main([*argv, "--quiet", "--no-cv", "--seed", "3"]) == 0
    second = ModelStore(tmp_path / "store").load("grasp-forest")
    assert second.version == "v0002" and second.metadata["cross_validation"] is None


def test_cli_trains_on_cornell_and_jacquard_folders_together(tmp_path: Path) -> None:
    write_cornell_folder([make_scene(seed=95 + k) for k in range(4)], tmp_path / "cornell")
    write_jacquard_folder([make_scene(seed=99 + k) for k in range(3)], tmp_path / "jacquard")
    config = tmp_path / "small.json"
    config.write_text(json.dumps({"forest": {"n_estimators": 8}, "n_jobs": 1, "ranking_folds": 3}))
    argv = ["--dataset", str(tmp_path / "cornell"), "--dataset", str(tmp_path / "jacquard")]
    argv += ["--store", str(tmp_path / "store"), "--config", str(config), "--no-cv", "--quiet"]
    assert main(argv) == 0
    stored = ModelStore(tmp_path / "store").load("grasp-forest")
    kinds = {entry["kind"]: entry["images"] for entry in stored.metadata["datasets"]}
    assert kinds == {"cornell": 4, "jacquard": 3}
    assert stored.metadata["locked_objects"] == "included"
    # The ranking study ran inside training and its calibration travels with the model.
    study = stored.metadata["ranking_study"]
    assert study["folds"] == 3 and study["images"] >= 3
    assert stored.model.calibration is not None and stored.model.first_step_weight == study["first_step_weight"]


@pytest.mark.parametrize(
    ("setup", "message"),
    [
        (lambda root: root / "missing", "not found"),
        (lambda root: (root / "empty").mkdir() or root / "empty", "no Cornell samples"),
    ],
)
def test_cli_refuses_bad_datasets(tmp_path: Path, capsys: pytest.CaptureFixture[str], setup, message: str) -> None:
    dataset = setup(tmp_path)
    assert main(["--dataset", str(dataset), "--store", str(tmp_path / "store"), "--quiet"]) == 2
    assert message in capsys.readouterr().err


def test_cli_refuses_a_bad_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "bad.json"
    config.write_text('{"trees": 3}')
    assert main(["--dataset", str(tmp_path), "--config", str(config)]) == 2
    assert "bad config" in capsys.readouterr().err


@pytest.mark.real_data
def test_training_on_cornell_publishes_a_model_that_ranks_labels(cornell_dir: Path, tmp_path: Path) -> None:
    assert main(["--dataset", str(cornell_dir), "--store", str(tmp_path), "--no-cv", "--quiet"]) == 0
    stored = ModelStore(tmp_path).load("grasp-forest")
    meta = stored.metadata
    assert meta["datasets"][0]["images"] == 70 and meta["datasets"][0]["positives"] == 326
    assert 300 < len(meta["selected_features"]) < 1500
    # Sanity on the training data itself (not a generalisation claim: CV does that): labelled positives outrank
    # labelled negatives.
    from app.datasets.cornell import CornellDataset
    from app.training.labelled_features import labelled_features

    samples = (CornellDataset(cornell_dir).load(s) for s in ("pcd0100", "pcd0120", "pcd0140"))
    labelled = labelled_features(samples, feature_set_name=stored.model.feature_set_name)
    proba = stored.model.probability(labelled.features)
    assert proba[labelled.labels == 1].mean() > proba[labelled.labels == 0].mean()


def test_recipe_study_runs_every_variant(tmp_path: Path) -> None:
    from app.training.recipe_study import main as recipe_main
    from app.training.recipe_study import variants

    names = set(variants(TrainingConfig()))
    assert {"selected, w=none", "selected, w=accuracy", "selected, w=thesis", "all 2110, w=thesis"} <= names
    write_cornell_folder([make_scene(seed=150 + k) for k in range(5)], tmp_path / "data")
    assert recipe_main(["--dataset", str(tmp_path / "data"), "--out", str(tmp_path / "out")]) == 0
    report = json.loads((tmp_path / "out" / "recipe.json").read_text())
    assert set(report["variants"]) == names
    assert report["variants"]["all 2110, w=thesis"]["selected_features"] == 2110


def test_a_search_only_model_proposes_candidates_but_cannot_rank_or_be_published(rows, tmp_path: Path) -> None:
    model = fit_model(rows, SMALL, search_only=True)
    assert model.forest is None and model.selected_columns.size == 0
    full = fit_model(rows, SMALL)
    np.testing.assert_array_equal(model.scorer.weights, full.scorer.weights)
    np.testing.assert_array_equal(model.positive_sizes_px, full.positive_sizes_px)
    frame = make_scene(seed=70, sample_id="pcd0100").sample.frame
    np.testing.assert_array_equal(
        GraspDetector(model).candidates(frame).params, GraspDetector(full).candidates(frame).params
    )
    with pytest.raises(ValueError, match="cannot rank"):
        model.probability(rows.features)
    with pytest.raises(ModelStoreError, match="search-only"):
        ModelStore(tmp_path).publish("grasp-forest", model, {})
    assert not (tmp_path / "grasp-forest").exists()


def test_search_rounds_before_the_last_need_no_forest() -> None:
    """train_model fits only the scorer before the last round; fitting a whole model in every round, as it once
    did, gives the same final model bit for bit (the rounds' candidates come from the first step alone)."""
    samples = [make_scene(seed=90 + k, sample_id=f"pcd{200 + k:04d}").sample for k in range(4)]
    config = dataclasses.replace(SMALL, search_rounds=2, ranking_folds=0)
    model, _ = train_model(samples, config)
    frames, rescaled = training_frames(samples, config)
    every_round = fit_model(training_rows(frames, seed=config.seed, feature_set_name=config.feature_set), config)
    for _ in range(config.search_rounds):
        detector = GraspDetector(every_round, training_detector_config(config, "search rounds"))
        rows_k = training_rows(
            frames,
            seed=config.seed,
            feature_set_name=config.feature_set,
            candidate_source=lambda s, _found, d=detector: d.candidates(s.frame).params,
            rescaled=rescaled,
        )
        every_round = fit_model(rows_k, config)
    every_round.first_step_weight = model.first_step_weight  # set by the (here disabled) ranking study
    assert model.forest is not None and model.fingerprint() == every_round.fingerprint()


def test_the_training_search_follows_its_config_not_detections_default() -> None:
    """The search rounds and the ranking study search as ``search_per_opening`` and ``ranking_per_opening`` say
    (v0006's recipe: the plain top candidates), whatever detection's default; the quota in the search rounds makes
    other candidates and so another model."""
    assert SearchConfig().per_opening
    assert not TrainingConfig().search_per_opening and not TrainingConfig().ranking_per_opening
    for rounds, ranking in ((False, True), (True, False)):
        config = dataclasses.replace(SMALL, search_per_opening=rounds, ranking_per_opening=ranking)
        assert training_detector_config(config, "search rounds").search.per_opening is rounds
        study = training_detector_config(config, "ranking study")
        assert study.search.per_opening is ranking and study.first_step_weight == 0.0
    assert training_detector_config(SMALL, "search rounds").first_step_weight is None  # the model's own
    samples = [make_scene(seed=90 + k, sample_id=f"pcd{200 + k:04d}").sample for k in range(4)]
    config = dataclasses.replace(SMALL, search_rounds=1, ranking_folds=0)
    plain, plain_rows = train_model(samples, config)
    shared, shared_rows = train_model(samples, dataclasses.replace(config, search_per_opening=True))
    assert plain.fingerprint() != shared.fingerprint()
    plain_counts, shared_counts = (
        np.unique(rows.params[rows.kinds == "search", 3], return_counts=True)[1] for rows in (plain_rows, shared_rows)
    )
    assert plain_counts.max() > 0.5 * plain_counts.sum()  # the plain search leans on the smallest opening
    assert shared_counts.size == 6 and (np.abs(shared_counts / shared_counts.mean() - 1) < 0.25).all()


def test_a_robots_trial_frames_are_mirrored_only_when_asked() -> None:
    scenes = [make_scene(seed=80 + k, small=True, sample_id=f"pcd{300 + k:04d}").sample for k in range(2)]
    samples = [scenes[0], dataclasses.replace(scenes[1], trial_labels=True)]
    for mirror_trials, expected in ((False, {"pcd0300"}), (True, {"pcd0300", "pcd0301"})):
        rows = training_rows(samples, seed=0, config=ExampleConfig(random_per_image=2), mirror_trials=mirror_trials)
        assert set(rows.sample_ids[rows.mirrored].tolist()) == expected
        assert set(rows.sample_ids[~rows.mirrored].tolist()) == {"pcd0300", "pcd0301"}
    assert not training_rows(samples, seed=0, config=ExampleConfig(random_per_image=2), mirror=False).mirrored.any()


def _penalised_log_loss(scorer: StripLinearScorer, features: np.ndarray, labels: np.ndarray, c: float) -> float:
    """scikit-learn's L2 logistic objective in the standardised space the scorer was fitted in."""
    additive = features[:, ADDITIVE_COLUMNS].astype(np.float64)
    scale = additive.std(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    coef = scorer.weights.reshape(-1).astype(np.float64) * scale  # back to the standardised coefficients
    logits = scorer.score(features).astype(np.float64)
    y = np.where(labels == 1, 1.0, -1.0)
    return float(0.5 * coef @ coef + c * np.logaddexp(0.0, -y * logits).sum())


def test_the_newton_scorer_reaches_the_lbfgs_optimum_or_nearer(rows) -> None:
    newton = fit_scorer(rows.features, rows.labels, 0.05, 0, "newton-cholesky")
    lbfgs = fit_scorer(rows.features, rows.labels, 0.05, 0, "lbfgs")
    a = newton.score(rows.features).astype(np.float64)
    b = lbfgs.score(rows.features).astype(np.float64)
    assert np.corrcoef(a, b)[0, 1] > 0.999
    assert np.abs(a - b).mean() < 0.05 * b.std()
    assert _penalised_log_loss(newton, rows.features, rows.labels, 0.05) <= (
        _penalised_log_loss(lbfgs, rows.features, rows.labels, 0.05) * (1 + 1e-4)  # float32 weights
    )


def test_the_selection_forest_grows_on_the_configured_share_of_the_rows(rows, monkeypatch) -> None:
    """``selection_rows`` below 1 fits the selection forest on a seeded random subset of that size (the same for the
    same seed, another for another seed); 1 fits it on every row."""
    import app.training.train as train_module

    seen: list[int] = []
    real_forest = train_module._forest

    def recording(config, weighting=None):
        forest = real_forest(config, weighting)
        fit = forest.fit
        forest.fit = lambda X, y: (seen.append(len(y)), fit(X, y))[1]
        return forest

    monkeypatch.setattr(train_module, "_forest", recording)
    n = len(rows.labels)
    half = dataclasses.replace(SMALL, selection_rows=0.5)
    first = select_columns(rows.features, rows.labels, half)
    assert seen == [round(n * 0.5)]
    assert np.array_equal(first, select_columns(rows.features, rows.labels, half))
    assert not np.array_equal(first, select_columns(rows.features, rows.labels, dataclasses.replace(half, seed=1)))
    select_columns(rows.features, rows.labels, dataclasses.replace(SMALL, selection_rows=1.0))
    assert seen[-1] == n


def test_the_float32_lbfgs_scorer_stops_near_the_float64_one(rows) -> None:
    """The same L-BFGS on float32 rows stops where the float64 run does: the same scores and objective to within
    rounding (unlike Newton's steps, it is not meant to go further)."""
    float32 = fit_scorer(rows.features, rows.labels, 0.05, 0, "lbfgs-float32")
    float64 = fit_scorer(rows.features, rows.labels, 0.05, 0, "lbfgs")
    a = float32.score(rows.features).astype(np.float64)
    b = float64.score(rows.features).astype(np.float64)
    assert np.corrcoef(a, b)[0, 1] > 0.9999
    assert np.abs(a - b).mean() < 1e-3 * b.std()  # tight enough that Newton's steps, which go further, fail it
    loss32 = _penalised_log_loss(float32, rows.features, rows.labels, 0.05)
    assert abs(loss32 - _penalised_log_loss(float64, rows.features, rows.labels, 0.05)) <= 1e-5 * loss32


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"scorer_solver": "sgd"}, "scorer_solver must be one of"),
        ({"mirror_trials": "yes"}, "mirror_trials must be true or false"),
        ({"mirror": 1}, "mirror must be true or false"),
        ({"search_per_opening": "yes"}, "search_per_opening must be true or false"),
        ({"ranking_per_opening": 0}, "ranking_per_opening must be true or false"),
        ({"selection_rows": 0}, "selection_rows must be a share"),
        ({"selection_rows": 1.5}, "selection_rows must be a share"),
        ({"selection_rows": True}, "selection_rows must be a share"),
        ({"selection_rows": "half"}, "selection_rows must be a share"),
        ({"excluded_feature_groups": ["vfh", "colour"]}, "excluded_feature_groups must name groups"),
        ({"excluded_feature_groups": "vfh"}, "excluded_feature_groups must name groups"),
        ({"feature_set": "thesis-v1", "excluded_feature_groups": ["ctx"]}, "excluded_feature_groups must name"),
        ({"execution_stage_features": ["clearance_m", "ranking_log_odds"]}, "execution_stage_features must be"),
        ({"execution_stage_features": ["grip_force_n"]}, "execution_stage_features must be"),
        ({"execution_stage_features": []}, "execution_stage_features must be"),
        ({"forest": {"min_samples_leaf": 0}}, "forest.min_samples_leaf must be an integer"),
        ({"forest": {"min_samples_leaf": 2.5}}, "forest.min_samples_leaf must be an integer"),
        ({"booster": {"n_estimators": 0}}, "booster.n_estimators must be an integer"),
        ({"booster": {"learning_rate": 0}}, r"booster.learning_rate must be in \(0, 1\]"),
        ({"booster": {"feature_fraction": 1.5}}, r"booster.feature_fraction must be in \(0, 1\]"),
        ({"booster": True}, "booster must be null or the booster's settings"),
        ({"booster": "lightgbm"}, "booster must be null or the booster's settings"),
        ({"scorer_blas_threads": 0}, "scorer_blas_threads must be an integer"),
        ({"scorer_blas_threads": 1.5}, "scorer_blas_threads must be an integer"),
        ({"scorer_blas_threads": True}, "scorer_blas_threads must be an integer"),
    ],
)
def test_config_refuses_bad_solver_and_switches(values: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        TrainingConfig.from_dict(values)


def test_excluded_feature_groups_are_never_read_and_the_rest_selected_as_before(rows) -> None:
    """Excluding a group leaves its columns out of the selection and the forest; with nothing excluded the
    selection is what it always was (the columns of a forest on every feature)."""
    from app.core.features.registry import feature_groups, feature_set

    groups = feature_groups(feature_set("thesis-v1").names)
    every = select_columns(rows.features, rows.labels, SMALL)
    config = TrainingConfig.from_dict({**SMALL.as_dict(), "excluded_feature_groups": ["vfh", "img.colour"]})
    assert config.excluded_feature_groups == ("vfh", "img.colour")
    kept = select_columns(rows.features, rows.labels, config)
    assert kept.size > 0
    assert not np.isin(kept, np.concatenate([groups["vfh"], groups["img.colour"]])).any()
    assert not np.array_equal(kept, every)
    model = fit_model(rows, config)
    np.testing.assert_array_equal(model.selected_columns, kept)
    assert model.forest.n_features_in_ == kept.size
    unselected = dataclasses.replace(config, select_features=False)
    assert select_columns(rows.features, rows.labels, unselected).size == 2110 - 308 - 90
    with pytest.raises(ValueError, match="leaves the forest no feature"):
        TrainingConfig(feature_set="thesis-v1", excluded_feature_groups=tuple(groups))


def test_a_leaf_size_bounds_every_leaf_of_the_forest(rows) -> None:
    """``forest.min_samples_leaf`` reaches the trees: no leaf holds fewer training rows."""
    config = dataclasses.replace(SMALL, forest=ForestConfig(n_estimators=4, min_samples_leaf=10))
    model = fit_model(rows, config)
    for tree in model.forest.estimators_:
        leaves = tree.tree_.children_left == -1
        assert tree.tree_.n_node_samples[leaves].min() >= 10
    grown_out = fit_model(rows, dataclasses.replace(SMALL, forest=ForestConfig(n_estimators=4)))
    assert min(t.tree_.n_node_samples[t.tree_.children_left == -1].min() for t in grown_out.forest.estimators_) < 10


def test_a_booster_is_fitted_on_the_selected_columns_and_averaged_with_the_forest(rows, tmp_path: Path) -> None:
    """With ``booster`` set, the model's probability is the mean of the forest's and the booster's, both on the
    selected columns; the store saves and loads it with the same answers and fingerprint. Without it, the forest
    alone, as before."""
    config = TrainingConfig.from_dict({**SMALL.as_dict(), "booster": {"n_estimators": 20, "num_leaves": 7}})
    assert config.booster is not None and config.booster.n_estimators == 20
    assert TrainingConfig.from_dict(config.as_dict()) == config
    model = fit_model(rows, config)
    plain = fit_model(rows, SMALL)
    assert plain.booster is None
    np.testing.assert_array_equal(model.selected_columns, plain.selected_columns)
    selected = rows.features[:, model.selected_columns]
    forest = np.clip(model.forest.predict_proba(selected)[:, 1], 0.0, 1.0)
    boosted = model.booster.probability(selected)
    assert not np.allclose(forest, boosted)
    np.testing.assert_allclose(model.probability(rows.features), 0.5 * (forest + boosted))
    np.testing.assert_array_equal(
        plain.probability(rows.features), np.clip(plain.forest.predict_proba(selected)[:, 1], 0.0, 1.0)
    )
    assert boosted[rows.labels == 1].mean() > boosted[rows.labels == 0].mean() + 0.3
    # Fitted again with the same seed: the same trees.
    assert fit_model(rows, config).booster.digest() == model.booster.digest()
    store = ModelStore(tmp_path / "store")
    store.publish("grasp-forest", model, {})
    loaded = store.load("grasp-forest").model
    np.testing.assert_array_equal(loaded.probability(rows.features), model.probability(rows.features))
    assert loaded.fingerprint() == model.fingerprint() != plain.fingerprint()


def test_the_scorer_fit_runs_under_its_blas_cap_and_restores_the_count(rows, monkeypatch) -> None:
    """With ``blas_threads`` the fit sees that many BLAS threads and the process's count is back after it; two
    capped fits give the same scorer bit for bit, and None leaves the count alone during the fit."""
    import app.training.train as train_module

    seen: list[int] = []
    fit = train_module.LogisticRegression.fit

    def recording(self, X, y, *args, **kwargs):
        seen.append(max(p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"))
        return fit(self, X, y, *args, **kwargs)

    monkeypatch.setattr(train_module.LogisticRegression, "fit", recording)
    before = [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]
    with threadpool_limits(limits=2, user_api="blas"):  # a count the cap must change, on any machine
        first = fit_scorer(rows.features, rows.labels, 0.05, 0, "lbfgs-float32", blas_threads=1)
        inside = [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]
        uncapped = fit_scorer(rows.features, rows.labels, 0.05, 0, "lbfgs-float32")
    second = fit_scorer(rows.features, rows.labels, 0.05, 0, "lbfgs-float32", blas_threads=1)
    assert seen[0] == 1 and seen[2] == 1
    assert seen[1] == min(2, max(before))  # the uncapped fit ran at the count set around it
    assert all(n == min(2, b) for n, b in zip(inside, before, strict=True))  # restored after the capped fit
    assert [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"] == before
    assert np.array_equal(first.weights, second.weights)
    assert np.allclose(first.weights, uncapped.weights, rtol=1e-3, atol=1e-6)


def test_the_blas_cap_is_part_of_the_config() -> None:
    config = TrainingConfig.from_dict({"scorer_blas_threads": 1})
    assert config.scorer_blas_threads == 1 and config.as_dict()["scorer_blas_threads"] == 1
    assert TrainingConfig().scorer_blas_threads is None


@pytest.mark.parametrize(
    "config", sorted((Path(__file__).resolve().parents[2] / "app" / "training" / "configs").glob("*.json")), ids=str
)
def test_every_shipped_training_config_reads_as_a_config(config: Path) -> None:
    """Each file of ``app/training/configs`` (what ``--config`` is given) parses, its keys all fields, its values
    valid; a stage config names features a stage can read."""
    read = TrainingConfig.from_file(config)
    keys = json.loads(config.read_text())
    assert set(keys) <= set(read.as_dict())
    if "execution_stage_features" in keys:
        assert read.execution_stage_features == tuple(keys["execution_stage_features"])
