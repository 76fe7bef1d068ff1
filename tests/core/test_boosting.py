from __future__ import annotations

import contextlib
import pickle

import lightgbm
import numpy as np
import pytest

from app.core.boosting import BoostedTrees, BoosterSettings

SETTINGS = BoosterSettings(n_estimators=15, num_leaves=7, min_child_samples=5)


def _rows(seed: int, n: int = 400) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    features = rng.normal(size=(n, 6)).astype(np.float32)
    labels = (features[:, 0] + 0.5 * features[:, 1] + 0.3 * rng.normal(size=n) > 0).astype(np.int8)
    return features, labels


def test_boosted_trees_learn_the_rule_and_survive_pickling_as_their_text() -> None:
    features, labels = _rows(0)
    trees = BoostedTrees.fit(features, labels, SETTINGS, seed=3, n_jobs=1)
    held_out, truth = _rows(1)
    probability = trees.probability(held_out)
    assert probability.shape == (len(truth),) and ((probability >= 0) & (probability <= 1)).all()
    assert np.mean((probability > 0.5) == truth) > 0.85
    state = trees.__getstate__()
    assert set(state) == {"model_text", "n_features_in_"}  # the LightGBM booster is rebuilt, never saved
    copy = pickle.loads(pickle.dumps(trees))
    np.testing.assert_array_equal(copy.probability(held_out), probability)
    assert copy.digest() == trees.digest()
    assert BoostedTrees.fit(features, labels, SETTINGS, seed=3, n_jobs=1).digest() == trees.digest()
    assert BoostedTrees.fit(features, labels, SETTINGS, seed=4, n_jobs=1).digest() != trees.digest()
    assert trees.probability(held_out[:0]).shape == (0,)


@pytest.mark.parametrize("nan_in_training", [False, True])
def test_the_packed_walk_gives_lightgbms_own_probabilities(nan_in_training: bool) -> None:
    """The compiled walk of the packed trees gives LightGBM's raw scores to the bit, NaNs included (sent to the
    side LightGBM chose when training saw them, else where 0 goes), and its probabilities to the last bit of the
    exponential."""
    features, labels = _rows(0, n=2000)
    if nan_in_training:
        features[::7, 1] = np.nan
    trees = BoostedTrees.fit(features, labels, BoosterSettings(n_estimators=40, num_leaves=15), seed=1, n_jobs=1)
    held_out, _ = _rows(2, n=500)
    held_out[::5, 1] = np.nan
    held_out[::11, 0] = 0.0
    lightgbms = trees.booster.predict(held_out, raw_score=True, num_threads=1)
    np.testing.assert_array_equal(trees.raw_score(held_out), lightgbms)
    assert np.isnan(held_out).any() and np.unique(lightgbms).size > 50
    expected = trees.booster.predict(held_out, num_threads=1)
    np.testing.assert_allclose(trees.probability(held_out), expected, rtol=1e-15, atol=0)


@pytest.mark.parametrize(
    ("features", "labels", "expectation"),
    [
        (np.zeros((10, 3)), np.array([0, 1] * 5), contextlib.nullcontext()),
        (np.zeros((10, 3)), np.zeros(10), pytest.raises(ValueError, match="labels of both classes")),
        (np.zeros((10, 3)), np.array([0, 2] * 5), pytest.raises(ValueError, match="labels of both classes")),
        (np.zeros((10, 3)), np.array([0, 1] * 4), pytest.raises(ValueError, match=r"features \(n, k\)")),
        (np.zeros(10), np.array([0, 1] * 5), pytest.raises(ValueError, match=r"features \(n, k\)")),
    ],
)
def test_fit_refuses_rows_it_cannot_learn_from(features, labels, expectation) -> None:
    with expectation:
        BoostedTrees.fit(features, labels, SETTINGS, seed=0)


def test_probability_refuses_the_wrong_width_and_a_model_that_is_not_binary() -> None:
    features, labels = _rows(0)
    trees = BoostedTrees.fit(features, labels, SETTINGS, seed=0)
    with pytest.raises(ValueError, match=r"expected \(n, 6\) features"):
        trees.probability(features[:, :5])
    regression = lightgbm.train(
        {"objective": "regression", "verbosity": -1}, lightgbm.Dataset(features, label=labels.astype(float)), 3
    )
    with pytest.raises(ValueError, match="a grasp booster is binary"):
        BoostedTrees(regression.model_to_string())


@pytest.mark.parametrize(
    ("values", "expectation"),
    [
        ({}, contextlib.nullcontext()),
        ({"n_estimators": 0}, pytest.raises(ValueError, match=r"booster\.n_estimators")),
        ({"n_estimators": 2.0}, pytest.raises(ValueError, match=r"booster\.n_estimators")),
        ({"num_leaves": 1}, pytest.raises(ValueError, match=r"booster\.num_leaves")),
        ({"min_child_samples": True}, pytest.raises(ValueError, match=r"booster\.min_child_samples")),
        ({"learning_rate": 0.0}, pytest.raises(ValueError, match=r"booster\.learning_rate")),
        ({"bagging_fraction": 1.01}, pytest.raises(ValueError, match=r"booster\.bagging_fraction")),
        ({"feature_fraction": "all"}, pytest.raises(ValueError, match=r"booster\.feature_fraction")),
    ],
)
def test_settings_are_checked_when_made(values: dict, expectation) -> None:
    with expectation:
        BoosterSettings(**values)


def test_full_row_bagging_switches_bagging_off() -> None:
    assert BoosterSettings(bagging_fraction=1.0).lightgbm_params(0, 1)["bagging_freq"] == 0
    assert BoosterSettings().lightgbm_params(0, 1)["bagging_freq"] == 1
