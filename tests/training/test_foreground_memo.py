from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

import app.training.foreground_memo as memo_module
from app.core.detector import GraspDetector
from app.core.features.extract import extract
from app.core.foreground import ForegroundConfig, find_foreground
from app.core.rgbd import RGBDFrame
from app.datasets.sample import GraspSample
from app.errors import NoObjectFound
from app.training.examples import ExampleConfig
from app.training.foreground_memo import ForegroundMemo
from app.training.labelled_features import training_rows
from app.training.train import fit_model
from tests.factories import make_scene
from tests.training.test_train import SMALL


def _count_finds(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    calls: list[int] = []

    def counted(frame, **kwargs):
        calls.append(1)
        return find_foreground(frame, **kwargs)

    monkeypatch.setattr(memo_module, "find_foreground", counted)
    return calls


def test_the_memo_finds_a_frames_foreground_once_and_hands_back_the_same(monkeypatch) -> None:
    frame = make_scene(seed=3, n_objects=2).sample.frame
    config = ForegroundConfig()
    expected = find_foreground(frame, config=config)
    calls = _count_finds(monkeypatch)
    memo = ForegroundMemo(config)
    first, second = memo.find("a", frame), memo.find("a", frame)
    assert len(calls) == 1 and len(memo) == 1
    for found in (first, second):
        assert found.source == expected.source and found.region == expected.region
        assert found.labels is not None and found.labels.dtype == np.int32
        for name in ("mask", "objects", "labels"):
            assert np.array_equal(getattr(found, name), getattr(expected, name)), name
        assert found.n_objects == expected.n_objects
    memo.find("b", frame)
    assert len(calls) == 2  # another key is another frame


def test_the_memo_remembers_that_a_frame_has_no_object(monkeypatch) -> None:
    empty = RGBDFrame(rgb=np.full((120, 160, 3), 200, np.uint8), depth_m=np.full((120, 160), 0.8, np.float32))
    calls = _count_finds(monkeypatch)
    memo = ForegroundMemo()
    for _ in range(2):
        with pytest.raises(NoObjectFound):
            memo.find(0, empty)
    assert len(calls) == 1


def test_training_rows_are_the_same_with_the_memo_and_it_serves_every_round(monkeypatch) -> None:
    """Two rounds of rows (the second with the search's candidates) share one memo: the rows equal those found
    without it, bit for bit, and each frame copy's foreground is found once."""
    scenes = [make_scene(seed=60 + k, sample_id=f"pcd{400 + k:04d}").sample for k in range(2)]
    samples: list[GraspSample] = [*scenes, dataclasses.replace(scenes[0], sample_id="pcd0402", trial_labels=True)]
    examples = ExampleConfig(random_per_image=4)
    model = fit_model(training_rows(samples, seed=0, config=examples), SMALL)
    detector = GraspDetector(model)
    given: list[bool] = []

    def search(sample: GraspSample, found) -> np.ndarray:
        given.append(found is not None)
        return detector.candidates(sample.frame, foreground=found).params

    calls = _count_finds(monkeypatch)
    memo = ForegroundMemo()
    options = {"seed": 0, "config": examples, "mirror_trials": False, "feature_set_name": "plus-v1"}
    for source in (None, search):
        plain = training_rows(
            samples, candidate_source=None if source is None else lambda s, _f: search(s, None), **options
        )
        kept = training_rows(samples, candidate_source=source, foregrounds=memo, **options)
        assert np.array_equal(plain.features, kept.features) and np.array_equal(plain.params, kept.params)
    copies = 2 * len(scenes) + 1  # the labelled frames and their mirror images; the trial frame unmirrored
    assert len(memo) == copies and len(calls) == copies
    assert given.count(True) == copies  # the search was handed every copy's foreground


def test_extract_reads_a_given_object_mask_and_refuses_a_misshaped_one() -> None:
    sample = make_scene(seed=5).sample
    params = np.array([r.as_array() for r in sample.positives[:3]])
    objects = find_foreground(sample.frame).objects
    assert np.array_equal(
        extract(sample.frame, params, feature_set_name="plus-v1"),
        extract(sample.frame, params, feature_set_name="plus-v1", objects=objects),
    )
    elsewhere = np.zeros_like(objects)
    assert not np.array_equal(
        extract(sample.frame, params, feature_set_name="plus-v1"),
        extract(sample.frame, params, feature_set_name="plus-v1", objects=elsewhere),
    )
    with pytest.raises(ValueError, match="objects mask shape"):
        extract(sample.frame, params, feature_set_name="plus-v1", objects=objects[:-1])


def test_the_detectors_candidates_take_a_found_foreground_or_a_mask_not_both() -> None:
    samples = [make_scene(seed=50 + k, sample_id=f"pcd{500 + k:04d}").sample for k in range(2)]
    detector = GraspDetector(fit_model(training_rows(samples, seed=0, config=ExampleConfig(random_per_image=4)), SMALL))
    frame = samples[0].frame
    found = find_foreground(frame, config=detector.foreground_config)
    assert np.array_equal(detector.candidates(frame).params, detector.candidates(frame, foreground=found).params)
    with pytest.raises(ValueError, match="not both"):
        detector.candidates(frame, mask=found.mask, foreground=found)


def test_a_pickled_memo_arrives_empty_and_still_finds() -> None:
    frame = make_scene(seed=3).sample.frame
    memo = ForegroundMemo(ForegroundConfig())
    memo.find("a", frame)
    copy = pickle.loads(pickle.dumps(memo))
    assert len(copy) == 0 and copy.config == memo.config
    assert np.array_equal(copy.find("a", frame).mask, memo.find("a", frame).mask) and len(copy) == 1
