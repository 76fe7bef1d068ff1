from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from app.core.metrics import CORNELL_METRIC
from app.core.rectangles import iou_matrix, rectangles_to_array
from app.training.augment import mirror_sample
from app.training.examples import ExampleConfig, image_examples
from app.training.labelled_features import training_rows
from tests.factories import make_scene


@pytest.fixture(scope="module")
def sample():
    return make_scene(seed=31, n_objects=2).sample


def test_examples_hold_the_labels_and_the_mined_kinds(sample) -> None:
    examples = image_examples(sample, np.random.default_rng(0))
    n_pos, n_neg = len(sample.positives), len(sample.negatives)
    kinds = examples.kinds.tolist()
    assert kinds.count("labelled") == n_pos + n_neg
    assert examples.labels[:n_pos].all() and not examples.labels[n_pos : n_pos + n_neg].any()
    assert kinds.count("random") == ExampleConfig().random_per_image
    for kind in ("rotated", "shifted", "scaled"):
        assert kinds.count(kind) == n_pos


def test_mined_rectangles_are_labelled_by_the_metric(sample) -> None:
    examples = image_examples(sample, np.random.default_rng(1))
    positives = rectangles_to_array(sample.positives)
    mined = examples.kinds != "labelled"
    expected = CORNELL_METRIC.match_matrix(examples.params[mined], positives).any(axis=1)
    np.testing.assert_array_equal(examples.labels[mined], expected)
    random_rows = examples.kinds == "random"
    assert iou_matrix(examples.params[random_rows], positives).max() < 0.1
    assert not examples.labels[examples.kinds == "rotated"].any()  # in this scene no turned positive matches another


def test_search_candidates_are_added_and_labelled(sample) -> None:
    positive = sample.positives[0].as_array()
    offsets = np.array([[2.0, 1.0, 0.05, 0.0, 0.0], [300.0, 0.0, 0.0, 0.0, 0.0]])  # a near match, a far miss
    candidates = positive[None, :] + offsets
    examples = image_examples(sample, np.random.default_rng(2), candidates=candidates)
    rows = examples.kinds == "search"
    assert examples.labels[rows].tolist() == [1, 0]


def test_a_synthetic_images_rows_are_thinned_to_their_share_and_a_real_ones_are_not(sample) -> None:
    """``synthetic_row_share``: a synthetic frame keeps a random subset of exactly the rows it would have had (the
    same draws before it), about that share of them; a real frame keeps every row, whatever the share."""
    synthetic = replace(sample, synthetic=True)
    every = image_examples(synthetic, np.random.default_rng(4))
    third = image_examples(synthetic, np.random.default_rng(4), ExampleConfig(synthetic_row_share=0.3))
    full = {tuple(row) for row in np.round(every.params, 9).tolist()}
    assert {tuple(row) for row in np.round(third.params, 9).tolist()} <= full
    assert 0.1 * len(every.labels) <= len(third.labels) <= 0.5 * len(every.labels)
    real = image_examples(sample, np.random.default_rng(4), ExampleConfig(synthetic_row_share=0.3))
    np.testing.assert_array_equal(real.params, image_examples(sample, np.random.default_rng(4)).params)
    for share in (0.0, 1.5, True):
        with pytest.raises(ValueError, match="synthetic_row_share"):
            ExampleConfig(synthetic_row_share=share)


def test_training_rows_are_deterministic_and_mirrored(sample) -> None:
    first = training_rows([sample], seed=5)
    second = training_rows([sample], seed=5)
    np.testing.assert_array_equal(first.features, second.features)
    assert first.mirrored.sum() == (~first.mirrored).sum()
    assert set(first.sample_ids.tolist()) == {sample.sample_id}
    other = training_rows([sample], seed=6)
    assert not np.array_equal(first.params, other.params)


def test_mirroring_twice_gives_the_sample_back(sample) -> None:
    twice = mirror_sample(mirror_sample(sample))
    np.testing.assert_array_equal(twice.frame.rgb, sample.frame.rgb)
    np.testing.assert_allclose(rectangles_to_array(twice.positives), rectangles_to_array(sample.positives), atol=1e-9)
    assert twice.frame.intrinsics == sample.frame.intrinsics


def test_a_mirrored_grasp_sees_the_mirrored_image(sample) -> None:
    """Colour histograms and geometry are mirror-symmetric: equal on a rectangle and its mirror image, once the
    strips are matched (the mirror reverses the closing direction, so top and bottom trade places)."""
    from app.core.features.extract import extract
    from app.core.features.registry import feature_groups

    mirrored = mirror_sample(sample)
    a = extract(sample.frame, list(sample.positives))
    b = extract(mirrored.frame, list(mirrored.positives))
    groups = feature_groups()
    colour_a = a[:, groups["img.colour"]].reshape(-1, 2, 3, 15)
    colour_b = b[:, groups["img.colour"]].reshape(-1, 2, 3, 15)[:, :, ::-1]
    np.testing.assert_allclose(colour_a, colour_b, atol=0.03)  # up to a sample or two of rounding at pixel edges
    np.testing.assert_allclose(a[:, groups["geom"]], b[:, groups["geom"]])


def test_training_rows_in_parallel_equal_one_at_a_time() -> None:
    """Images worked on concurrently give the rows one worker gives, in the same order."""
    samples = [replace(make_scene(seed=s, n_objects=1).sample, sample_id=f"scene{s}") for s in (41, 42, 43)]
    serial = training_rows(samples, seed=3, workers=1)
    parallel = training_rows(samples, seed=3, workers=3)
    np.testing.assert_array_equal(serial.features, parallel.features)
    np.testing.assert_array_equal(serial.params, parallel.params)
    np.testing.assert_array_equal(serial.sample_ids, parallel.sample_ids)
    assert len(set(serial.sample_ids.tolist())) == 3
