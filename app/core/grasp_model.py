"""The trained model the detector runs: selected features, the weighted forest, the first-step scorer, and the
grasp sizes seen in training."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.core.boosting import BoostedTrees
from app.core.calibration import ProbabilityCalibration
from app.core.execution_ranking import ExecutionRanker
from app.core.features.registry import feature_set
from app.core.foreground import ForegroundConfig
from app.core.forest import WeightedRandomForestClassifier
from app.core.geometric_ranking import GeometricRanker
from app.core.linear_scorer import StripLinearScorer
from app.core.scale import ScaleConfig
from app.core.sizes import search_sizes


@dataclass(eq=False)
class GraspModel:
    """Everything detection needs from training.

    Attributes:
        feature_set_name: layout of the full vectors the model reads (e.g. ``thesis-v1``).
        selected_columns: (k,) indices into that layout of the features the forest uses, ascending.
        forest: classifier over the selected features; class 1 = graspable. ``None`` makes a *search-only*
            model, which proposes the first step's candidates but cannot rank them: training's search rounds before
            the last need nothing more (:func:`app.training.train.train_model`), and the store refuses to publish
            one.
        scorer: the search's linear first step over the additive strip histograms.
        positive_sizes_px: (m, 2) opening and jaw length (pixels) of the training positives, for the search's sizes.
        first_step_weight: how much the first step's σ(log-odds) weighs in the ranking (see
            :mod:`app.core.detector`).
        scale_config: the canonical scale the model was trained at (:mod:`app.core.scale`); ``None`` (models made
            before frames were resampled) means frames are used at their own scale.
        calibration: the map from the ranking score to the probability that a grasp holds
            (:mod:`app.core.calibration`); ``None``: the ranking score is reported as it is.
        ranking_study: what the out-of-fold study that chose the weight and the calibration found (plain data).
        foreground_config: the cues of the automatic foreground the model was trained with
            (:mod:`app.core.foreground`); ``None``: the default cues.
        size_percentiles: the percentiles of the training positives' openings and jaws whose every pair the search
            tries without a gripper (:func:`app.core.sizes.search_sizes`); ``None``: the thesis configuration's.
        positive_weights: (m,) weight of each training positive in those percentiles (one over its image's count,
            so every image counts alike); ``None``: unweighted.
        booster: boosted trees on the same selected features (:mod:`app.core.boosting`), whose probability is
            averaged with the forest's; ``None`` (the default, and every model before it): the forest alone.
        geometric_ranker: the ranking's learnt second stage over the blended score and the rectangle's geometry
            (:mod:`app.core.geometric_ranking`); ``None`` (every model before v0007): the blended score ranks.
        execution_ranker: the execution stage learnt from a robot's trials (:mod:`app.core.execution_ranking`),
            which re-orders the best executable candidates when the checks have metres; ``None``: it does not.
    """

    feature_set_name: str
    selected_columns: NDArray[np.intp]
    forest: WeightedRandomForestClassifier | None
    scorer: StripLinearScorer
    positive_sizes_px: NDArray[np.float64]
    first_step_weight: float = 0.075
    scale_config: ScaleConfig | None = None
    calibration: ProbabilityCalibration | None = None
    ranking_study: dict | None = None
    foreground_config: ForegroundConfig | None = None
    size_percentiles: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    positive_weights: NDArray[np.float64] | None = None
    booster: BoostedTrees | None = None
    geometric_ranker: GeometricRanker | None = None
    execution_ranker: ExecutionRanker | None = None

    def __post_init__(self) -> None:
        size = feature_set(self.feature_set_name).size
        if self.forest is None:
            if np.asarray(self.selected_columns).size:
                raise ValueError("a search-only model (no forest) selects no columns")
            if self.booster is not None:
                raise ValueError("a search-only model (no forest) has no booster")
            return
        cols = np.asarray(self.selected_columns)
        if cols.ndim != 1 or cols.size == 0 or cols.min() < 0 or cols.max() >= size or (np.diff(cols) <= 0).any():
            raise ValueError(f"selected_columns must be ascending indices into the {size} features")
        if self.forest.n_features_in_ != cols.size:
            raise ValueError(f"forest reads {self.forest.n_features_in_} features, {cols.size} are selected")
        if 1 not in self.forest.classes_:
            raise ValueError(f"forest classes {self.forest.classes_.tolist()} lack the graspable class 1")
        if self.booster is not None and self.booster.n_features_in_ != cols.size:
            raise ValueError(f"booster reads {self.booster.n_features_in_} features, {cols.size} are selected")

    @property
    def scale(self) -> ScaleConfig:
        """How frames are brought to the model's scale."""
        return self.scale_config if self.scale_config is not None else ScaleConfig(mode="none")

    @property
    def label_sizes_px(self) -> NDArray[np.float64]:
        """(k, 2) opening × jaw sizes the search tries without a gripper (canonical pixels)."""
        if self.size_percentiles is None:
            return search_sizes(self.positive_sizes_px)
        return search_sizes(self.positive_sizes_px, *self.size_percentiles, weights=self.positive_weights)

    @property
    def foreground(self) -> ForegroundConfig:
        """The automatic foreground's cues."""
        return self.foreground_config if self.foreground_config is not None else ForegroundConfig()

    @property
    def selected_names(self) -> list[str]:
        """Names of the selected features."""
        names = feature_set(self.feature_set_name).names
        return [names[i] for i in self.selected_columns]

    def fingerprint(self) -> str:
        """sha256 over everything the model learnt and every setting that shapes its answers: the selected columns,
        each tree's nodes, the tree weights, the scorer, the sizes, the ranking weight, the calibration and the
        configs. Two trainings that made the same model give the same fingerprint; the artefact's own bytes
        differ between any two saves (the zip's timestamps and skops's object ids), so they cannot say that."""
        digest = hashlib.sha256()

        def add(value: object) -> None:
            if isinstance(value, np.ndarray):
                digest.update(f"{value.dtype}{value.shape}".encode())
                digest.update(np.ascontiguousarray(value).tobytes())
            else:
                digest.update(repr(value).encode())

        add(self.feature_set_name)
        add(np.asarray(self.selected_columns))
        if self.forest is not None:
            for tree in self.forest.estimators_:
                nodes = tree.tree_
                for array in (nodes.children_left, nodes.children_right, nodes.feature, nodes.threshold, nodes.value):
                    add(np.asarray(array))
            add(np.asarray(self.forest.tree_weights_))
            add(np.asarray(self.forest.classes_))
        add(np.asarray(self.scorer.weights))
        add(float(self.scorer.bias))
        add(np.asarray(self.positive_sizes_px))
        add(None if self.positive_weights is None else np.asarray(self.positive_weights))
        add(float(self.first_step_weight))
        if self.calibration is not None:
            add(np.asarray(self.calibration.scores))
            add(np.asarray(self.calibration.probabilities))
        # As repr((scale, foreground, percentiles)) read, with the foreground's text leaving out options added off.
        foreground = "None" if self.foreground_config is None else self.foreground_config.fingerprint_text()
        digest.update(f"({self.scale_config!r}, {foreground}, {self.size_percentiles!r})".encode())
        if self.booster is not None:  # after everything else, so a model without one keeps its fingerprint
            digest.update(self.booster.digest())
        if self.geometric_ranker is not None:  # likewise
            digest.update(self.geometric_ranker.digest())
        if self.execution_ranker is not None:  # likewise
            digest.update(self.execution_ranker.digest())
        return digest.hexdigest()

    def probability(self, features: NDArray[np.floating]) -> NDArray[np.float64]:
        """P(graspable) (n,) for full feature vectors (n, D) of the model's feature set: the forest's, or its mean
        with the booster's when the model has one; ``ValueError`` for a search-only model."""
        if self.forest is None:
            raise ValueError("a search-only model (no forest) cannot rank candidates")
        size = feature_set(self.feature_set_name).size
        if features.ndim != 2 or features.shape[1] != size:
            raise ValueError(f"expected (n, {size}) {self.feature_set_name} vectors, got shape {features.shape}")
        if features.shape[0] == 0:
            return np.zeros(0)
        selected = features[:, self.selected_columns]
        proba = self.forest.predict_proba(selected)
        graspable = np.clip(proba[:, int(np.flatnonzero(self.forest.classes_ == 1)[0])], 0.0, 1.0)
        # (the clip: the weighted vote sum can overshoot 1 by a rounding error)
        if self.booster is not None:
            graspable = 0.5 * (graspable + self.booster.probability(selected))
        return graspable
