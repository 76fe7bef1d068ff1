"""The ranking's second stage: the blended score and the rectangle's geometry against the object, learnt.

The forest judges a rectangle by how its pixels look; its top probabilities on one object often differ by a percent
or two, and the top one may sit on a tip, a corner, or draw its jaws on the object. The second stage reads the
blended ranking score (:func:`app.core.detection.ranking_probability`) as a log-odds beside the pad band's
geometry (:mod:`app.core.strip_profile`: how much of the opening the object spans, how far off-centre it was, the
contacts' antipodal angle, the offset from the object's middle along its principal axes, the jaws' overlap with the
object, whether there is any object between the jaws) in one logistic model:

    P(right) = σ(bias + w₀ · logit(blended) + Σ wₖ · featureₖ)

Its weights are fitted inside training on out-of-fold candidates (:mod:`app.training.ranking_oof`: each held-out
image's candidates under a model that did not see it, right or wrong by its labels), like the blend weight and the
calibration, so no weight is chosen on the frames that then measure it. Every feature is pixels and the mask, so
the same weights serve every camera and gripper; what a particular gripper cannot do is a veto
(:mod:`app.core.grasp_checks`), not a weight.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.core.strip_profile import FEATURE_NAMES

#: Blended scores are clipped to [ε, 1 − ε] before their log-odds.
EPSILON = 1e-4


def log_odds(probability: NDArray[np.float64]) -> NDArray[np.float64]:
    """logit(p), p clipped to [``EPSILON``, 1 − ``EPSILON``]."""
    p = np.clip(np.asarray(probability, dtype=np.float64), EPSILON, 1.0 - EPSILON)
    return np.log(p / (1.0 - p))


@dataclass(eq=False)
class GeometricRanker:
    """The fitted second stage: ``weights`` (1 + len(``feature_names``),) for the blended score's log-odds then each
    feature, and ``bias``."""

    weights: NDArray[np.float64]
    bias: float
    feature_names: tuple[str, ...] = FEATURE_NAMES

    def __post_init__(self) -> None:
        weights = np.asarray(self.weights, dtype=np.float64)
        if weights.shape != (1 + len(self.feature_names),) or not np.isfinite(weights).all():
            raise ValueError(f"weights must be {1 + len(self.feature_names)} finite numbers, got {weights.shape}")
        if tuple(self.feature_names) != FEATURE_NAMES:
            raise ValueError(f"a ranker of the features {self.feature_names} cannot read {FEATURE_NAMES}")
        self.weights = weights

    def score(self, blended: NDArray[np.float64], features: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n,) the second stage's probability for blended scores (n,) and pad-band features (n, k)."""
        inputs = np.column_stack([log_odds(blended), features])
        return 1.0 / (1.0 + np.exp(-(inputs @ self.weights + self.bias)))

    def digest(self) -> bytes:
        """Bytes for the model's fingerprint."""
        return np.ascontiguousarray(self.weights).tobytes() + repr((float(self.bias), self.feature_names)).encode()


def fit_geometric_ranker(
    blended: NDArray[np.float64], features: NDArray[np.float64], correct: NDArray[np.bool_], c: float = 1.0
) -> GeometricRanker:
    """Logistic regression of ``correct`` on the blended score's log-odds and the features (L2, inverse strength
    ``c``), over out-of-fold candidates; ``ValueError`` when ``correct`` holds one class only."""
    from sklearn.linear_model import LogisticRegression  # (training only: the service never fits)

    labels = np.asarray(correct, dtype=bool)
    if labels.all() or not labels.any():
        raise ValueError("the second stage needs right and wrong candidates to learn from")
    inputs = np.column_stack([log_odds(blended), np.asarray(features, dtype=np.float64)])
    fitted = LogisticRegression(C=c, max_iter=1000).fit(inputs, labels)
    return GeometricRanker(weights=fitted.coef_[0].astype(np.float64), bias=float(fitted.intercept_[0]))
