"""A random forest whose trees vote with weights (the thesis's "weighted random forest", after Winham et al. 2013).

Trees are grown as scikit-learn's ``RandomForestClassifier`` grows them (a ``DecisionTreeClassifier`` per tree,
``max_features`` candidate features per split, bootstrap as row counts), then each tree ``t`` gets a weight ``w_t``
and ``predict_proba(x) = Σ_t w_t · p_t(x)`` with ``Σ_t w_t = 1``. ``weighting``:

* ``"none"`` — every tree weighs the same (a plain random forest);
* ``"accuracy"`` — the tree's accuracy on rows it did not learn from: its out-of-bag rows with ``bootstrap=True``,
  otherwise a held-out ``validation_fraction`` of the training rows (the trees then learn from the rest) — Winham
  et al.'s tree weighting;
* ``"thesis"`` — that accuracy × the mean normalised importance (forest impurity importance ÷ its maximum) of the
  distinct features the tree splits on. The thesis defines w = n_v × f̄_s, the tree's count of majority votes times
  the average score of its most important features; held-out accuracy is n_v normalised by the row count.

A tree with no evaluation rows (tiny data) is weighted by its training accuracy; if every weight is zero the trees
weigh the same. The thesis's configuration is 64 trees, gini, ``max_features = "log2"``, no depth limit,
``min_samples_split = 2`` and no bootstrap, the defaults here.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from joblib import Parallel, delayed
from numpy.typing import ArrayLike, NDArray
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.tree import DecisionTreeClassifier
from sklearn.utils import check_random_state
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import _check_sample_weight, check_is_fitted, validate_data

from app.core.forest_walk import PackedForest

Weighting = Literal["none", "accuracy", "thesis"]
_MAX_SEED = np.iinfo(np.int32).max


def _grow(
    tree: DecisionTreeClassifier,
    X: NDArray[np.float32],
    y: NDArray[np.intp],
    counts: NDArray[np.float64],
) -> DecisionTreeClassifier:
    return tree.fit(X, y, sample_weight=counts, check_input=False)


def _mean_importance(trees: list[DecisionTreeClassifier]) -> NDArray[np.float64]:
    importances = np.mean([t.feature_importances_ for t in trees], axis=0)
    total = importances.sum()
    return importances / total if total > 0 else importances


def scoring_rows(rows: NDArray[np.intp] | NDArray[np.bool_], counts: NDArray[np.float64]) -> NDArray[np.intp]:
    """The rows (indices) a tree is scored on: ``rows`` (indices or a mask), or, when that is empty (nothing held
    out), the rows it trained on (``counts`` > 0)."""
    rows = np.flatnonzero(rows) if rows.dtype == bool else rows
    return np.flatnonzero(counts > 0) if rows.size == 0 else rows


def _accuracy(
    tree: DecisionTreeClassifier, X: NDArray[np.float32], y: NDArray[np.intp], rows: NDArray[np.intp] | None
) -> float:
    """The tree's accuracy on ``X``, ``y`` (or on their ``rows``)."""
    if rows is not None:
        X, y = X[rows], y[rows]
    return float(np.mean(tree.predict(X, check_input=False) == y))


class WeightedRandomForestClassifier(ClassifierMixin, BaseEstimator):
    """Random forest with weighted tree votes; see the module docstring for ``weighting``.

    Attributes (after ``fit``): ``classes_``, ``n_features_in_``, ``estimators_`` (the trees),
    ``tree_weights_`` (n_estimators,) summing to 1, ``tree_scores_`` (each tree's held-out accuracy),
    ``feature_importances_`` (mean impurity importance, summing to 1).
    """

    def __init__(
        self,
        n_estimators: int = 64,
        *,
        criterion: str = "gini",
        max_features: int | float | str | None = "log2",
        max_depth: int | None = None,
        min_samples_split: int | float = 2,
        min_samples_leaf: int | float = 1,
        bootstrap: bool = False,
        weighting: Weighting = "thesis",
        validation_fraction: float = 0.2,
        n_jobs: int | None = None,
        random_state: int | np.random.RandomState | None = None,
    ) -> None:
        self.n_estimators = n_estimators
        self.criterion = criterion
        self.max_features = max_features
        self.max_depth = max_depth
        self.min_samples_split = min_samples_split
        self.min_samples_leaf = min_samples_leaf
        self.bootstrap = bootstrap
        self.weighting = weighting
        self.validation_fraction = validation_fraction
        self.n_jobs = n_jobs
        self.random_state = random_state

    def _check_params(self) -> None:
        if self.weighting not in ("none", "accuracy", "thesis"):
            raise ValueError(f"weighting must be 'none', 'accuracy' or 'thesis', got {self.weighting!r}")
        if not isinstance(self.n_estimators, int | np.integer) or self.n_estimators < 1:
            raise ValueError(f"n_estimators must be a positive integer, got {self.n_estimators!r}")
        if not 0.0 <= self.validation_fraction < 1.0:
            raise ValueError(f"validation_fraction must be in [0, 1), got {self.validation_fraction}")

    def fit(self, X: ArrayLike, y: ArrayLike, sample_weight: ArrayLike | None = None) -> WeightedRandomForestClassifier:
        """Grow the trees on (X, y) and weight them."""
        self._check_params()
        X, y = validate_data(self, X, y, dtype=np.float32, order="C")
        check_classification_targets(y)
        self.classes_, y_encoded = np.unique(y, return_inverse=True)
        weights = _check_sample_weight(sample_weight, X, dtype=np.float64)
        rng = check_random_state(self.random_state)
        n = X.shape[0]
        order = rng.permutation(n)
        held_out = int(n * self.validation_fraction) if self.weighting != "none" and not self.bootstrap else 0
        validation, train = order[:held_out], np.sort(order[held_out:])
        seeds = rng.randint(_MAX_SEED, size=self.n_estimators)
        trees, tree_counts = [], []
        for seed in seeds:
            counts = np.zeros(n)
            if self.bootstrap:
                draws = np.random.RandomState(seed).randint(0, len(train), len(train))
                np.add.at(counts, train[draws], 1.0)
            else:
                counts[train] = 1.0
            tree_counts.append(counts * weights)
            trees.append(
                DecisionTreeClassifier(
                    criterion=self.criterion,
                    max_features=self.max_features,
                    max_depth=self.max_depth,
                    min_samples_split=self.min_samples_split,
                    min_samples_leaf=self.min_samples_leaf,
                    random_state=seed,
                )
            )
        # Threads: the tree builder releases the GIL (as RandomForestClassifier does).
        self.estimators_ = Parallel(n_jobs=self.n_jobs, prefer="threads")(
            delayed(_grow)(tree, X, y_encoded, counts) for tree, counts in zip(trees, tree_counts, strict=True)
        )
        self.feature_importances_ = _mean_importance(self.estimators_)
        self.tree_scores_ = self._tree_scores(X, y_encoded, validation, tree_counts)
        self.tree_weights_ = self._weights()
        self._pack()
        return self

    def _tree_scores(
        self,
        X: NDArray[np.float32],
        y: NDArray[np.intp],
        validation: NDArray[np.intp],
        tree_counts: list[NDArray[np.float64]],
    ) -> NDArray[np.float64]:
        """Each tree's accuracy on the rows it did not learn from: its out-of-bag rows with ``bootstrap``, else the
        held-out ``validation`` rows, or its training rows when none are held out (``weighting="none"``).

        Without ``bootstrap`` every tree has the same rows, so they are gathered once, and not at all when they
        are every row (a feature-selection fit would otherwise copy all of X once per tree). The trees predict in
        threads (the tree walk releases the GIL)."""
        if self.bootstrap:
            tasks = [
                (tree, X, y, scoring_rows(counts == 0, counts))
                for tree, counts in zip(self.estimators_, tree_counts, strict=True)
            ]
        else:
            rows = scoring_rows(validation, tree_counts[0])
            X_rows, y_rows = (X, y) if rows.size == X.shape[0] else (X[rows], y[rows])
            tasks = [(tree, X_rows, y_rows, None) for tree in self.estimators_]
        # Threads on this machine, even under a Dask backend (app.training.backend): a cluster would be sent every
        # tree and X again for a few milliseconds of prediction each.
        scores = Parallel(n_jobs=self.n_jobs, require="sharedmem")(delayed(_accuracy)(*task) for task in tasks)
        return np.array(scores, dtype=np.float64)

    def _weights(self) -> NDArray[np.float64]:
        n = len(self.estimators_)
        if self.weighting == "none":
            return np.full(n, 1.0 / n)
        raw = self.tree_scores_.copy()
        if self.weighting == "thesis":
            peak = self.feature_importances_.max()
            normalised = self.feature_importances_ / peak if peak > 0 else self.feature_importances_
            for k, tree in enumerate(self.estimators_):
                split_features = np.unique(tree.tree_.feature[tree.tree_.feature >= 0])
                raw[k] *= normalised[split_features].mean() if split_features.size else 0.0
        total = raw.sum()
        return raw / total if total > 0 else np.full(n, 1.0 / n)

    def truncated(self, n_estimators: int, weighting: Weighting | None = None) -> WeightedRandomForestClassifier:
        """A fitted copy holding the first ``n_estimators`` trees, re-weighted (optionally with another weighting).

        Trees are grown independently, so the first n trees of a forest are an n-tree forest: one fit serves a
        study of forest sizes, and one set of trees compares weightings.
        """
        check_is_fitted(self)
        if not 1 <= n_estimators <= len(self.estimators_):
            raise ValueError(f"n_estimators must be in [1, {len(self.estimators_)}], got {n_estimators}")
        copy = clone(self).set_params(n_estimators=n_estimators, weighting=weighting or self.weighting)
        copy.classes_, copy.n_features_in_ = self.classes_, self.n_features_in_
        if hasattr(self, "feature_names_in_"):
            copy.feature_names_in_ = self.feature_names_in_
        copy.estimators_ = self.estimators_[:n_estimators]
        copy.feature_importances_ = _mean_importance(copy.estimators_)
        copy.tree_scores_ = self.tree_scores_[:n_estimators]
        copy.tree_weights_ = copy._weights()
        copy._pack()
        return copy

    def predict_proba(self, X: ArrayLike) -> NDArray[np.float64]:
        """Weighted mean of the trees' class probabilities, (n, n_classes)."""
        check_is_fitted(self)
        X = validate_data(self, X, dtype=np.float32, order="C", reset=False)
        # A compiled walk of the trees packed into flat arrays (:mod:`app.core.forest_walk`): the same bits as summing
        # each tree's own ``tree_.predict`` × its weight in order, 0.8 against 1.5 ms on 100 rows in cache and 1.6
        # against 2.8 ms inside a detection.
        packed = getattr(self, "_packed", None)
        if packed is None:  # trees or weights set by hand rather than by fit
            packed = PackedForest.pack(self.estimators_, self.tree_weights_, len(self.classes_))
        return packed.predict_proba(X)

    def _pack(self) -> None:
        self._packed = PackedForest.pack(self.estimators_, self.tree_weights_, len(self.classes_))

    # The packed trees are derived data: left out of the saved state and rebuilt on loading.
    def __getstate__(self) -> dict:
        state = super().__getstate__()
        state.pop("_packed", None)
        return state

    def __setstate__(self, state: dict) -> None:
        super().__setstate__(state)
        if "tree_weights_" in state:
            self._pack()

    def predict(self, X: ArrayLike) -> NDArray:
        """The class with the highest weighted probability."""
        check_is_fitted(self)
        return self.classes_[np.argmax(self.predict_proba(X), axis=1)]
