from __future__ import annotations

import pickle

import numpy as np
import pytest
from sklearn.datasets import make_classification
from sklearn.tree import DecisionTreeClassifier

from app.core import parallel
from app.core.forest import WeightedRandomForestClassifier
from app.core.forest_walk import PackedForest, float32_at_most


def _reference(trees, weights, rows: np.ndarray, n_classes: int) -> np.ndarray:
    """The forest's sum as scikit-learn's own trees give it: weight × tree.predict_proba, in tree order."""
    total = np.zeros((len(rows), n_classes))
    for weight, tree in zip(weights, trees, strict=True):
        if weight > 0:
            total += weight * tree.predict_proba(rows)
    return total


@pytest.mark.parametrize("value", [0.1, 1 / 3, -2.5e-8, 1e30, 0.5, 3.0])
def test_thresholds_round_down_to_float32(value: float) -> None:
    rounded = float32_at_most(np.array([value]))[0]
    assert rounded.dtype == np.float32 and float(rounded) <= value
    assert float(np.nextafter(rounded, np.float32(np.inf))) > value  # the largest such float32


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("n_classes", [2, 3])
def test_packed_walk_gives_the_trees_bits(threads: int, n_classes: int) -> None:
    X, y = make_classification(
        n_samples=500, n_features=12, n_informative=6, n_classes=n_classes, random_state=n_classes
    )
    X = X.astype(np.float32)
    rng = np.random.default_rng(0)
    trees = [
        DecisionTreeClassifier(max_features=4, random_state=k).fit(X[rng.integers(0, 500, 500)], y) for k in range(7)
    ]
    weights = np.array([0.3, 0.0, 0.1, 0.2, 0.15, 0.05, 0.2])  # a tree of weight 0 is left out
    # Rows that sit exactly on thresholds and one float32 step either side, where float32 rounding would show.
    tree = trees[0].tree_
    split = np.flatnonzero(tree.children_left >= 0)[:40]
    on_threshold = np.repeat(X[:40], 3, axis=0)
    for k, node in enumerate(split):
        t = np.float32(tree.threshold[node])
        on_threshold[3 * k : 3 * k + 3, tree.feature[node]] = [
            np.nextafter(t, np.float32(-np.inf)),
            t,
            np.nextafter(t, np.float32(np.inf)),
        ]
    rows = np.ascontiguousarray(np.concatenate([X, on_threshold, X[:3] * np.float32(1.0001)]))
    parallel.set_threads(threads)
    try:
        packed = PackedForest.pack(trees, weights, n_classes)
        np.testing.assert_array_equal(packed.predict_proba(rows), _reference(trees, weights, rows, n_classes))
        assert packed.predict_proba(rows[:0]).shape == (0, n_classes)
    finally:
        parallel.set_threads(None)
    assert packed.roots.size == 6


def test_missing_values_go_where_the_tree_sends_them() -> None:
    X, y = make_classification(n_samples=400, n_features=6, random_state=3)
    X = X.astype(np.float32)
    X[::5, 0] = np.nan  # trees learn where a missing value goes (scikit-learn ≥ 1.3)
    X[1::7, 2] = np.nan
    trees = [DecisionTreeClassifier(random_state=k).fit(X, y) for k in range(3)]
    assert any(t.tree_.missing_go_to_left.any() for t in trees)
    weights = np.array([0.5, 0.25, 0.25])
    packed = PackedForest.pack(trees, weights, 2)
    np.testing.assert_array_equal(packed.predict_proba(X), _reference(trees, weights, X, 2))


def test_a_saved_forest_rebuilds_its_packed_trees() -> None:
    X, y = make_classification(n_samples=300, n_features=10, random_state=1)
    forest = WeightedRandomForestClassifier(n_estimators=8, random_state=0).fit(X, y)
    state = forest.__getstate__()
    assert "_packed" not in state  # derived data is not saved
    loaded = pickle.loads(pickle.dumps(forest))
    np.testing.assert_array_equal(loaded.predict_proba(X), forest.predict_proba(X))
    np.testing.assert_array_equal(
        forest.predict_proba(X), _reference(forest.estimators_, forest.tree_weights_, X.astype(np.float32), 2)
    )
