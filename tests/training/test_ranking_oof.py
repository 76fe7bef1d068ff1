from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.core.rectangles import rectangles_to_array
from app.training import ranking_oof
from app.training import train as train_module
from app.training.labelled_features import LabelledFeatures, training_rows
from app.training.ranking_oof import (
    WEIGHT_GRID,
    ImageCandidates,
    choose_ranking,
    out_of_fold,
    reciprocal_rank,
    returned_grasps,
    top1_rate,
)
from app.training.train import ForestConfig, GraspDetector, TrainingConfig, fit_model
from tests.factories import make_scene

SMALL = TrainingConfig(feature_set="thesis-v1", forest=ForestConfig(n_estimators=8), n_jobs=1)


@pytest.fixture(scope="module")
def samples() -> list:
    """Six scenes of three objects (two images each)."""
    scenes = [make_scene(seed=300 + k, n_objects=1, sample_id=f"s{k}").sample for k in range(6)]
    for k, sample in enumerate(scenes):
        object.__setattr__(sample, "object_id", f"object{k // 2}")
    return scenes


@pytest.fixture(scope="module")
def rows(samples) -> LabelledFeatures:
    """Their training rows, with the first step's candidates (kind search), and their mirror images."""
    first = fit_model(training_rows(samples, seed=0, mirror=False), SMALL)
    detector = GraspDetector(first)
    return training_rows(
        samples, seed=0, mirror=True, candidate_source=lambda s, _found: detector.candidates(s.frame).params
    )


def test_held_out_images_searched_side_by_side_give_what_one_at_a_time_gives(samples, rows) -> None:
    serial, _, _ = out_of_fold(rows, samples, SMALL, 3)
    threaded, _, _ = out_of_fold(rows, samples, dataclasses.replace(SMALL, n_jobs=2), 3)
    assert [i.sample_id for i in threaded] == [i.sample_id for i in serial]
    for a, b in zip(threaded, serial, strict=True):
        np.testing.assert_array_equal(a.params, b.params)
        np.testing.assert_array_equal(a.forest, b.forest)
        np.testing.assert_array_equal(a.correct, b.correct)


def test_the_held_out_searches_share_their_candidates_out_when_configured(samples, rows, monkeypatch) -> None:
    """``ranking_per_opening`` gives the study detection's per-opening quota; off (v0006's recipe) it searches
    plainly, whatever detection's default; the candidates differ between the two."""
    searched_with: list[bool] = []
    real_detector = ranking_oof.GraspDetector

    def recording_detector(model, config):
        searched_with.append(config.search.per_opening)
        return real_detector(model, config)

    monkeypatch.setattr(ranking_oof, "GraspDetector", recording_detector)
    plain, _, _ = out_of_fold(rows, samples, SMALL, 3)
    shared, _, _ = out_of_fold(rows, samples, dataclasses.replace(SMALL, ranking_per_opening=True), 3)
    assert searched_with == [False] * 3 + [True] * 3
    assert [i.sample_id for i in shared] == [i.sample_id for i in plain]
    pairs = zip(plain, shared, strict=True)
    assert any(a.params.shape != b.params.shape or (a.params != b.params).any() for a, b in pairs)


def test_every_image_is_scored_by_a_model_that_never_saw_its_object(samples, rows, monkeypatch) -> None:
    fitted_on: list[set[str]] = []
    real_fit = train_module.fit_model

    def recording_fit(subset: LabelledFeatures, config: TrainingConfig, columns=None):
        fitted_on.append(set(subset.object_ids.tolist()))
        return real_fit(subset, config, columns)

    monkeypatch.setattr(train_module, "fit_model", recording_fit)
    images, folds, grouped_by = out_of_fold(rows, samples, SMALL, 3)
    assert grouped_by == "object" and folds == 3 and len(fitted_on) == 3
    object_of = {s.sample_id: s.object_id for s in samples}
    for image in images:
        assert object_of[image.sample_id] not in fitted_on[image.fold], f"{image.sample_id} scored in sample"
    assert sorted(image.sample_id for image in images) == sorted(s.sample_id for s in samples)
    for image in images:  # the held-out model's own candidates, each labelled by the metric
        assert image.params.shape[0] == image.forest.size == image.first_step.size == image.correct.size > 0
        assert ((image.forest >= 0) & (image.forest <= 1)).all()


def test_images_labelled_by_a_robots_trials_stay_out_of_the_study_without_a_second_stage(
    samples, rows, monkeypatch
) -> None:
    """They label only what was tried: the study scores the labellers' images alone (their rows still train)."""
    trials = [dataclasses.replace(s, trial_labels=k < 2) for k, s in enumerate(samples)]
    scored: list[str] = []
    real = ranking_oof.out_of_fold

    def recording(rows_, samples_, *args, **kwargs):
        scored.extend(s.sample_id for s in samples_)
        return real(rows_, samples_, *args, **kwargs)

    monkeypatch.setattr(ranking_oof, "out_of_fold", recording)
    plain = dataclasses.replace(SMALL, geometric_ranking=False)
    choice = choose_ranking(rows, trials, plain, 2)
    assert choice is not None and choice.geometric_ranker is None
    assert sorted(scored) == ["s2", "s3", "s4", "s5"]
    every = [dataclasses.replace(s, trial_labels=True) for s in samples]
    assert choose_ranking(rows, every, plain, 2) is None


def test_the_second_stage_learns_from_the_tries_alone_of_a_robots_trials(samples, rows, monkeypatch) -> None:
    """With the second stage the trial images are scored too, but only their candidates matching a try are known,
    and the blend weight and the calibration still come from the labellers' images alone."""
    trials = [dataclasses.replace(s, trial_labels=k < 2) for k, s in enumerate(samples)]
    found: list = []
    real = ranking_oof.out_of_fold

    def recording(*args, **kwargs):
        result = real(*args, **kwargs)
        found.extend(result[0])
        return result

    monkeypatch.setattr(ranking_oof, "out_of_fold", recording)
    choice = choose_ranking(rows, trials, dataclasses.replace(SMALL, geometric_ranking=True), 2)
    assert choice is not None and choice.geometric_ranker is not None
    assert sorted(i.sample_id for i in found) == ["s0", "s1", "s2", "s3", "s4", "s5"]
    assert choice.images == 4  # the weight and the calibration: the labellers' images
    assert choice.second_stage is not None and choice.second_stage["trial_images"] == 2
    for image in found:
        assert image.geometry is not None and image.known is not None
        assert image.geometry.shape == (image.params.shape[0], len(choice.geometric_ranker.feature_names))
        if image.trials:  # known: exactly the candidates that match a try, lifted or not
            sample = trials[int(image.sample_id[1])]
            tried = list(sample.positives) + list(sample.negatives)
            expected = ranking_oof.CORNELL_METRIC.match_matrix(image.params, rectangles_to_array(tried)).any(axis=1)
            np.testing.assert_array_equal(image.known, expected)
        else:
            assert image.known.all()
    expected = 0
    for image in found:  # the known among each image's best SECOND_STAGE_TOP by the blend
        blend = ranking_oof.ranking_probability(image.forest, image.first_step, choice.first_step_weight)
        top = np.lexsort((-image.first_step, -blend))[: ranking_oof.SECOND_STAGE_TOP]
        expected += int(image.known[top].sum())
    assert choice.summary()["second_stage"]["candidates"] == expected


def test_the_choice_is_a_weight_of_the_grid_and_a_monotone_calibration(samples, rows) -> None:
    choice = choose_ranking(rows, samples, SMALL, 3)
    assert choice is not None
    assert choice.first_step_weight in WEIGHT_GRID and set(choice.mrr_by_weight) == set(WEIGHT_GRID)
    best = max(choice.mrr_by_weight.values())
    assert choice.mrr_by_weight[choice.first_step_weight] == best
    assert all(w >= choice.first_step_weight for w, v in choice.mrr_by_weight.items() if v == best)
    grid = np.linspace(0, 1, 101)
    calibrated = choice.calibration(grid)
    assert (np.diff(calibrated) >= 0).all() and ((calibrated >= 0) & (calibrated <= 1)).all()
    assert 6 <= choice.grasps <= 6 * 5 and choice.images == 6
    fixed = choose_ranking(rows, samples, SMALL, 3, fixed_weight=0.0)
    assert fixed is not None and fixed.first_step_weight == 0.0 and list(fixed.top1_by_weight) == [0.0]


def _image(forest: list[float], first_step: list[float], correct: list[bool], x0: float = 0.0) -> ImageCandidates:
    n = len(forest)
    params = np.column_stack([x0 + 50.0 * np.arange(n), np.zeros(n), np.zeros(n), np.full(n, 30.0), np.full(n, 10.0)])
    return ImageCandidates("i", params, np.array(first_step), np.array(forest), np.array(correct), 0)


def test_top1_and_the_returned_grasps_follow_the_blend() -> None:
    # The forest alone prefers the wrong first candidate; enough of the first step's vote picks the right one.
    image = _image([0.60, 0.55], [-4.0, 4.0], [False, True])
    assert top1_rate([image], 0.0) == 0.0 and top1_rate([image], 0.5) == 1.0
    assert reciprocal_rank([image], 0.0) == 0.5 and reciprocal_rank([image], 0.5) == 1.0
    scores, outcomes = returned_grasps([image], 0.5, top_k=2)
    assert scores.shape == (2,) and outcomes.tolist() == [True, False] and scores[0] > scores[1]


def test_training_stores_the_choice_in_the_model(samples, rows) -> None:
    model = train_module.choose_and_calibrate(fit_model(rows, SMALL), rows, samples, SMALL)
    assert model.calibration is not None and model.ranking_study is not None
    assert model.first_step_weight == model.ranking_study["first_step_weight"]
    off = TrainingConfig(feature_set="thesis-v1", forest=ForestConfig(n_estimators=8), n_jobs=1, ranking_folds=0)
    plain = train_module.choose_and_calibrate(fit_model(rows, off), rows, samples, off)
    assert plain.calibration is None and plain.first_step_weight == 0.075
