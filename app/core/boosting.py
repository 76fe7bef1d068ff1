"""Gradient-boosted trees beside the weighted forest (beyond the thesis): LightGBM's binary boosting on the same
selected features, whose probability :class:`app.core.grasp_model.GraspModel` averages with the forest's.

Why: the misses are ranking errors (a right grasp in the top 5, another first). With the first step's candidates
held fixed, the forest's own settings moved the ranking by no more than seed noise
(``reports/studies/forest_variants/``), while boosted trees, alone or averaged with the forest, ranked more of the
held-out images right in each of three pipeline seeds (``reports/studies/listwise/``). Boosting fits each tree to
what the trees before it got wrong; the forest averages trees grown independently, so the two err differently. In
the whole recipe the gain held without the simulated trials and vanished with them, so the training option that
adds them (``booster``) is off by default (``reports/studies/README.md``, *Boosted trees beside the forest*).

The fitted trees are kept as LightGBM's own model text: plain data, which the model store saves and loads without
trusting any LightGBM type. Detection walks them packed as the forest's trees are (:mod:`app.core.forest_walk`, one
compiled walk without the GIL), not through LightGBM's ``predict``, a call with its own checks and threads; the
packed walk gives LightGBM's raw scores (the same sums of the same leaf values in tree order, the thresholds
compared as LightGBM compares a float32 feature) and the sigmoid LightGBM applies.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any

import lightgbm
import numpy as np
from numpy.typing import NDArray

from app.core.forest_walk import MISSING_LEFT, PackedForest, float32_at_most


@dataclass(frozen=True)
class BoosterSettings:
    """LightGBM's binary boosting: ``n_estimators`` trees of at most ``num_leaves`` leaves, each leaf with at least
    ``min_child_samples`` rows, each tree on a random ``feature_fraction`` of the features and ``bagging_fraction``
    of the rows, its leaf values shrunk by ``learning_rate``. The defaults are those of the study
    (``reports/studies/listwise/``)."""

    n_estimators: int = 300
    learning_rate: float = 0.05
    num_leaves: int = 31
    min_child_samples: int = 20
    feature_fraction: float = 0.3
    bagging_fraction: float = 0.8

    def __post_init__(self) -> None:
        for key, low, high in (("n_estimators", 1, 10_000), ("num_leaves", 2, 4096), ("min_child_samples", 1, 10**6)):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise ValueError(f"booster.{key} must be an integer in [{low}, {high}], got {value!r}")
        for key in ("learning_rate", "feature_fraction", "bagging_fraction"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 < value <= 1.0:
                raise ValueError(f"booster.{key} must be in (0, 1], got {value!r}")

    def lightgbm_params(self, seed: int, n_jobs: int) -> dict[str, Any]:
        """The parameters of ``lightgbm.train``; deterministic for a given seed and thread count."""
        return {
            "objective": "binary",
            "learning_rate": self.learning_rate,
            "num_leaves": self.num_leaves,
            "min_data_in_leaf": self.min_child_samples,
            "feature_fraction": self.feature_fraction,
            "bagging_fraction": self.bagging_fraction,
            "bagging_freq": 1 if self.bagging_fraction < 1.0 else 0,
            "seed": seed,
            "num_threads": n_jobs,
            "deterministic": True,
            "force_row_wise": True,
            "verbosity": -1,
        }


class BoostedTrees:
    """A fitted binary booster over ``n_features_in_`` features; :meth:`probability` is P(graspable).

    Attributes:
        model_text: LightGBM's model text, everything the trees are.
        n_features_in_: the number of features (columns) it reads.
    """

    def __init__(self, model_text: str) -> None:
        self.model_text = model_text
        self._booster: lightgbm.Booster | None = None
        self._packed: tuple[PackedForest, float] | None = None
        self.n_features_in_ = self.booster.num_feature()
        if self.booster.params.get("objective", "binary").split()[0] != "binary":
            raise ValueError(f"a grasp booster is binary, this one is {self.booster.params['objective']!r}")
        self._packed_trees()  # refuses trees the walk cannot take now, not at the first detection

    @classmethod
    def fit(
        cls,
        features: NDArray[np.floating],
        labels: NDArray[np.integer],
        settings: BoosterSettings,
        *,
        seed: int,
        n_jobs: int = 1,
    ) -> BoostedTrees:
        """Boosted trees fitted on ``features`` (n, k) and ``labels`` (n,) in {0, 1}; ``n_jobs`` threads (-1 or
        0: LightGBM's default, every core)."""
        labels = np.asarray(labels)
        if features.ndim != 2 or labels.shape != (features.shape[0],):
            raise ValueError(f"features (n, k) and labels (n,) expected, got {features.shape} and {labels.shape}")
        if not np.isin(labels, (0, 1)).all() or np.unique(labels).size != 2:
            raise ValueError("boosting needs labels of both classes, 0 and 1")
        params = settings.lightgbm_params(seed, max(n_jobs, 0))
        data = lightgbm.Dataset(features, label=labels, params={"verbosity": -1})
        booster = lightgbm.train(params, data, num_boost_round=settings.n_estimators)
        return cls(booster.model_to_string())

    @property
    def booster(self) -> lightgbm.Booster:
        """LightGBM's booster, built from :attr:`model_text` when first asked for."""
        if self._booster is None:
            self._booster = lightgbm.Booster(model_str=self.model_text)
        return self._booster

    def probability(self, features: NDArray[np.floating]) -> NDArray[np.float64]:
        """P(graspable) (n,) for rows of the ``n_features_in_`` features (compared as float32): LightGBM's sigmoid
        of :meth:`raw_score` (to a rounding of the exponential: LightGBM's C++ ``exp`` and numpy's may differ in
        the last bit)."""
        raw = self.raw_score(features)
        return 1.0 / (1.0 + np.exp(-self._packed_trees()[1] * raw))

    def raw_score(self, features: NDArray[np.floating]) -> NDArray[np.float64]:
        """The sum of every tree's leaf value (n,), LightGBM's raw score to the bit."""
        if features.ndim != 2 or features.shape[1] != self.n_features_in_:
            raise ValueError(f"expected (n, {self.n_features_in_}) features, got shape {features.shape}")
        if features.shape[0] == 0:
            return np.zeros(0)
        packed, _ = self._packed_trees()
        return packed.predict_proba(np.ascontiguousarray(features, dtype=np.float32))[:, 0]

    def _packed_trees(self) -> tuple[PackedForest, float]:
        """The packed trees and the sigmoid's slope, made from the booster when first needed."""
        if self._packed is None:
            self._packed = _pack_dumped_trees(self.booster.dump_model())
        return self._packed

    def digest(self) -> bytes:
        """sha256 of the trees (the model text's tree section, without LightGBM's record of its parameters)."""
        trees = self.model_text.split("\nparameters:", 1)[0]
        return hashlib.sha256(trees.encode()).digest()

    # The booster and the packed trees are derived data: left out of the saved state and rebuilt from the text on
    # loading (as the forest repacks its trees), so the first detection does not pay for it.
    def __getstate__(self) -> dict:
        return {"model_text": self.model_text, "n_features_in_": self.n_features_in_}

    def __setstate__(self, state: dict) -> None:
        self.model_text = state["model_text"]
        self.n_features_in_ = state["n_features_in_"]
        self._booster = None
        self._packed = None
        self._packed_trees()


def _pack_dumped_trees(model: dict[str, Any]) -> tuple[PackedForest, float]:
    """LightGBM's dumped trees as a :class:`PackedForest` whose one "class" value sums to the raw score, and the
    sigmoid's slope. A split sends a NaN where LightGBM does: its default side when NaNs were seen in training
    (``missing_type`` NaN), else where 0 goes (``None``: LightGBM reads a NaN as 0). Anything else (categorical
    splits, zero as missing) is refused."""
    objective = str(model.get("objective", "binary")).split()
    slope = float(next((p.split(":")[1] for p in objective[1:] if p.startswith("sigmoid:")), 1.0))
    records: list[tuple[int, int, int, int]] = []
    leaf_values: list[float] = []
    roots: list[int] = []

    def add(node: dict[str, Any]) -> int:
        index = len(records)
        records.append((-1, 0, 0, 0))
        if "leaf_value" in node:
            records[index] = (-1, 0, len(leaf_values), 0)
            leaf_values.append(float(node["leaf_value"]))
            return index
        if node["decision_type"] != "<=" or node["missing_type"] not in ("None", "NaN"):
            raise ValueError(f"a {node['decision_type']} split with missing type {node['missing_type']} is not packed")
        threshold = float(node["threshold"])
        nan_left = bool(node["default_left"]) if node["missing_type"] == "NaN" else threshold >= 0.0
        bits = int(float32_at_most(np.array([threshold])).view(np.int32)[0])
        left = add(node["left_child"])
        right = add(node["right_child"])
        records[index] = (int(node["split_feature"]) | (MISSING_LEFT if nan_left else 0), bits, left, right)
        return index

    for tree in model["tree_info"]:
        roots.append(add(tree["tree_structure"]))
    packed = PackedForest(
        nodes=np.array(records, dtype=np.int32).reshape(-1, 4),
        leaf_value=np.array(leaf_values, dtype=np.float64).reshape(-1, 1),
        roots=np.array(roots, dtype=np.int32),
    )
    return packed, slope
