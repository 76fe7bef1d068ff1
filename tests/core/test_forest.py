from __future__ import annotations

import numpy as np
import pytest
from sklearn.datasets import make_classification
from sklearn.ensemble import RandomForestClassifier
from sklearn.utils.estimator_checks import parametrize_with_checks

from app.core.forest import WeightedRandomForestClassifier


def _expected_failures(estimator) -> dict[str, str]:
    # The one skipped check, for the reason scikit-learn gives for its own RandomForestClassifier: the validation
    # split, the bootstrap and the trees' feature draws are random per row, so weighting a row by 2 is not the same
    # random experiment as repeating it.
    return {
        "check_sample_weight_equivalence_on_dense_data": (
            "row-level randomness (validation split, bootstrap) makes sample_weight=2 differ from a repeated row"
        )
    }


@parametrize_with_checks(
    [
        WeightedRandomForestClassifier(n_estimators=8, random_state=0),
        WeightedRandomForestClassifier(n_estimators=8, weighting="accuracy", bootstrap=True, random_state=0),
        WeightedRandomForestClassifier(n_estimators=8, weighting="none", random_state=0),
    ],
    expected_failed_checks=_expected_failures,
)
def test_scikit_learn_contract(estimator, check) -> None:
    check(estimator)


@pytest.fixture(scope="module")
def data() -> tuple[np.ndarray, np.ndarray]:
    return make_classification(n_samples=600, n_features=40, n_informative=8, random_state=0)


def test_unweighted_forest_matches_a_plain_forest_in_accuracy(data) -> None:
    X, y = data
    ours = WeightedRandomForestClassifier(n_estimators=64, weighting="none", random_state=0).fit(X[:400], y[:400])
    plain = RandomForestClassifier(n_estimators=64, max_features="log2", bootstrap=False, random_state=0)
    plain.fit(X[:400], y[:400])
    assert abs(ours.score(X[400:], y[400:]) - plain.score(X[400:], y[400:])) < 0.05
    np.testing.assert_allclose(ours.tree_weights_, 1 / 64)


@pytest.mark.parametrize(
    ("weighting", "bootstrap"), [("accuracy", False), ("accuracy", True), ("thesis", False), ("thesis", True)]
)
def test_weights_are_normalised_and_follow_the_held_out_accuracy(data, weighting: str, bootstrap: bool) -> None:
    X, y = data
    forest = WeightedRandomForestClassifier(
        n_estimators=32, weighting=weighting, bootstrap=bootstrap, random_state=1
    ).fit(X, y)
    assert forest.tree_weights_.sum() == pytest.approx(1.0)
    assert (forest.tree_weights_ >= 0).all()
    assert forest.tree_scores_.min() > 0.5  # held-out accuracy of each tree on an easy problem
    assert forest.tree_weights_.std() > 0  # the trees do not all weigh the same
    raw = forest.tree_scores_.copy()
    if weighting == "thesis":
        importance = forest.feature_importances_ / forest.feature_importances_.max()
        raw *= [importance[np.unique(t.tree_.feature[t.tree_.feature >= 0])].mean() for t in forest.estimators_]
    np.testing.assert_allclose(forest.tree_weights_, raw / raw.sum())
    proba = forest.predict_proba(X[:5])
    manual = sum(
        w * t.predict_proba(X[:5].astype(np.float32))
        for w, t in zip(forest.tree_weights_, forest.estimators_, strict=True)
    )
    np.testing.assert_allclose(proba, manual)


@pytest.mark.parametrize(
    ("weighting", "bootstrap", "rows"),
    [("accuracy", False, "held out"), ("accuracy", True, "out of bag"), ("none", False, "trained on")],
)
def test_each_tree_is_scored_on_the_rows_it_did_not_learn_from(data, weighting: str, bootstrap: bool, rows) -> None:
    """``tree_scores_`` are each tree's accuracy on its own rows, recomputed here one tree at a time."""
    X, y = data
    X32 = X.astype(np.float32)
    forest = WeightedRandomForestClassifier(
        n_estimators=12, weighting=weighting, bootstrap=bootstrap, validation_fraction=0.25, random_state=4
    ).fit(X, y)
    rng = np.random.RandomState(4)
    order = rng.permutation(len(y))
    held_out = order[: int(len(y) * 0.25)] if rows == "held out" else None
    seeds = rng.randint(np.iinfo(np.int32).max, size=12)
    for tree, seed, score in zip(forest.estimators_, seeds, forest.tree_scores_, strict=True):
        if rows == "held out":
            chosen = held_out
        elif rows == "out of bag":
            drawn = np.random.RandomState(seed).randint(0, len(y), len(y))
            chosen = np.setdiff1d(np.arange(len(y)), drawn)  # no row is held out with bootstrap: train = every row
        else:
            chosen = np.arange(len(y))
        assert score == float(np.mean(tree.predict(X32[chosen]) == y[chosen]))


def test_a_useless_tree_gets_less_weight_than_a_good_one() -> None:
    """Stumps on a random single feature: under accuracy weighting, those that split on the signal weigh more than
    the 1/n of no weighting, those that split on noise less. (Under the thesis weighting this is not so: impurity
    importance averaged over the forest rewards features many stumps use, and here 125 of 128 use noise.)"""
    rng = np.random.default_rng(0)
    informative = rng.normal(size=(800, 1))
    y = (informative[:, 0] > 0).astype(int)
    X = np.hstack([informative, rng.normal(size=(800, 15))])
    forest = WeightedRandomForestClassifier(
        n_estimators=128, max_features=1, max_depth=1, weighting="accuracy", random_state=0
    ).fit(X, y)
    uses_signal = np.array([0 in t.tree_.feature for t in forest.estimators_])
    assert 0 < uses_signal.sum() < 128
    assert forest.tree_weights_[uses_signal].mean() > 1.0 / 128 > forest.tree_weights_[~uses_signal].mean()


def test_deterministic_for_a_seed(data) -> None:
    X, y = data
    a = WeightedRandomForestClassifier(n_estimators=16, random_state=3).fit(X, y).predict_proba(X)
    b = WeightedRandomForestClassifier(n_estimators=16, random_state=3, n_jobs=2).fit(X, y).predict_proba(X)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"weighting": "votes"}, "weighting must be"),
        ({"n_estimators": 0}, "n_estimators must be"),
        ({"validation_fraction": 1.0}, "validation_fraction"),
    ],
)
def test_bad_parameters(data, params: dict, match: str) -> None:
    X, y = data
    with pytest.raises(ValueError, match=match):
        WeightedRandomForestClassifier(**params).fit(X, y)


def test_truncated_forest_is_the_forest_of_its_first_trees(data) -> None:
    X, y = data
    big = WeightedRandomForestClassifier(n_estimators=32, weighting="accuracy", random_state=4).fit(X, y)
    small = big.truncated(8)
    assert len(small.estimators_) == 8 and small.tree_weights_.sum() == pytest.approx(1.0)
    scores = big.tree_scores_[:8]
    np.testing.assert_allclose(small.tree_weights_, scores / scores.sum())
    expected = sum(
        w * t.predict_proba(X.astype(np.float32)) for w, t in zip(small.tree_weights_, big.estimators_[:8], strict=True)
    )
    np.testing.assert_allclose(small.predict_proba(X), expected)
    np.testing.assert_allclose(big.truncated(8, "none").tree_weights_, 1 / 8)
    with pytest.raises(ValueError, match="n_estimators must be in"):
        big.truncated(33)


def test_prediction_is_the_weighted_sum_of_the_trees_probabilities(data) -> None:
    X, y = data
    forest = WeightedRandomForestClassifier(n_estimators=24, weighting="thesis", random_state=2).fit(X[:400], y[:400])
    rows = X[400:].astype(np.float32)
    manual = np.zeros((len(rows), 2))
    for weight, tree in zip(forest.tree_weights_, forest.estimators_, strict=True):
        if weight > 0:
            manual += weight * tree.predict_proba(rows)
    np.testing.assert_array_equal(forest.predict_proba(rows), manual)
    # A refit replaces the trees, and the walk follows.
    forest.fit(X[200:], y[200:])
    assert (
        forest.predict_proba(rows[:3]).tolist()
        == sum(
            w * t.predict_proba(rows[:3]) for w, t in zip(forest.tree_weights_, forest.estimators_, strict=True)
        ).tolist()
    )
