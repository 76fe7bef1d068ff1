"""The execution stage: which of the service's best candidates a gripper closing there would lift, learnt from a
robot's trials.

The forest judges a rectangle by how it looks against labels drawn by people; among its top twenty on one object
the ranking scores differ little, and what decides whether a robot lifts the object is often what the
checks in metres measure (:mod:`app.core.grasp_checks`): how far the grasp is from the object's top centre, how much
of the opening the object fills, how antipodal the contacts are, how much room the fingers have, how far inside the
object's edge the plates close, how far off the object's middle across the closing axis the grasp lies. The
execution stage reads those beside the ranking score in one logistic model of "lifted and held":

    P(lifted) = σ(bias + Σ wₖ · (featureₖ − meanₖ) / scaleₖ),  features ⊆ :data:`FEATURE_NAMES`

A check that could not be made (``None``) reads as its mean, so it moves nothing. A stage reads the features it
was fitted on (``feature_names``, in :data:`FEATURE_NAMES`' order): one published before a check existed (v0009's
has neither ``edge_margin_m`` nor ``across_offset_fraction``) keeps ranking as it did. Its weights are fitted in
training (:mod:`app.training.execution_trials`) on trials a robot made of a previous model's candidates spread
over its top twenty (``python -m clients.baxter_sim.collect --pick spread``), never on the seeds that then measure
it. It needs metres: with a gripper and intrinsics the detector re-orders its best :data:`POOL` executable
candidates by it; without them the ranking is the forest's. ``probability`` stays the forest's calibrated one; the
stage's own estimate is reported beside it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.core.geometric_ranking import log_odds
from app.core.grasp_checks import GraspCheck

#: What the stage reads of each candidate, in this order.
FEATURE_NAMES: tuple[str, ...] = (
    "ranking_log_odds",
    "centre_offset_m",
    "width_fraction",
    "antipodal_deg",
    "clearance_m",
    "edge_margin_m",
    "across_offset_fraction",
)
#: How many of the best executable candidates (after thinning) the stage re-orders.
POOL = 20
#: Clearances beyond this many metres either way tell nothing more (and an unbounded one would dominate).
CLEARANCE_CLIP_M = 0.05
#: The features a stage fitted before ``edge_margin_m`` existed reads (v0009's).
FEATURES_BEFORE_EDGE_MARGIN: tuple[str, ...] = FEATURE_NAMES[:5]


def readable_features(names: object) -> bool:
    """Whether ``names`` (a tuple) can be a stage's features: some of :data:`FEATURE_NAMES`, each once, in its order."""
    return isinstance(names, tuple) and bool(names) and names == tuple(n for n in FEATURE_NAMES if n in names)


def execution_features(
    ranking_scores: Sequence[float] | NDArray[np.float64],
    checks: Sequence[GraspCheck | dict],
    max_opening_m: float,
) -> NDArray[np.float64]:
    """(n, len(:data:`FEATURE_NAMES`)) the stage's inputs for candidates with these ranking scores and checks
    (:class:`GraspCheck`, or the API's ``checks`` objects as a robot recorded them); NaN where a check is missing.
    ``width_fraction`` is the object's width between the pads over the gripper's widest opening."""
    if max_opening_m <= 0:
        raise ValueError(f"max_opening_m must be positive, got {max_opening_m}")

    def value(check: GraspCheck | dict, name: str) -> float:
        got = check.get(name) if isinstance(check, dict) else getattr(check, name)
        return np.nan if got is None else float(got)

    rows = []
    for check in checks:
        width = value(check, "width_m")
        clearance = value(check, "clearance_m")
        rows.append(
            [
                value(check, "centre_offset_m"),
                width / max_opening_m,
                value(check, "antipodal_deg"),
                np.clip(clearance, -CLEARANCE_CLIP_M, CLEARANCE_CLIP_M),
                value(check, "edge_margin_m"),  # (bounded by app.core.plate_edge.EDGE_REACH_M)
                value(check, "across_offset_fraction"),  # (0 through the middle, 1 at the end, more past it)
            ]
        )
    geometry = np.asarray(rows, dtype=np.float64).reshape(-1, len(FEATURE_NAMES) - 1)
    scores = np.asarray(ranking_scores, dtype=np.float64).reshape(-1)
    if scores.size != geometry.shape[0]:
        raise ValueError(f"{scores.size} ranking scores for {geometry.shape[0]} checks")
    return np.column_stack([log_odds(scores), geometry])


def validate_logistic(model: object, size: int) -> None:
    """Check a fitted logistic model's ``weights``, ``means`` and ``scales`` (each ``size`` finite numbers, made
    float arrays in place; scales positive) and its finite ``bias``; ``ValueError`` saying which is wrong."""
    for name in ("weights", "means", "scales"):
        array = np.asarray(getattr(model, name), dtype=np.float64)
        if array.shape != (size,) or not np.isfinite(array).all():
            raise ValueError(f"{name} must be {size} finite numbers, got {array.shape}")
        setattr(model, name, array)
    if (model.scales <= 0).any():  # type: ignore[attr-defined]
        raise ValueError("scales must be positive")
    if not np.isfinite(model.bias):  # type: ignore[attr-defined]
        raise ValueError("bias must be finite")


@dataclass(eq=False)
class ExecutionRanker:
    """The fitted stage: ``weights`` and ``bias`` over the standardised features ``feature_names`` (``means``,
    ``scales``), a subset of :data:`FEATURE_NAMES` in its order."""

    weights: NDArray[np.float64]
    bias: float
    means: NDArray[np.float64]
    scales: NDArray[np.float64]
    feature_names: tuple[str, ...] = FEATURE_NAMES

    def __post_init__(self) -> None:
        self.feature_names = tuple(self.feature_names)
        size = len(self.feature_names)
        if not readable_features(self.feature_names):
            raise ValueError(f"a stage of the features {self.feature_names} cannot read {FEATURE_NAMES}")
        validate_logistic(self, size)

    def probability(self, features: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n,) P(lifted) for features (n, k) of :func:`execution_features` (the columns of this stage's features
        are read); a missing one reads as its mean."""
        x = np.asarray(features, dtype=np.float64).reshape(-1, len(FEATURE_NAMES))
        # (C order, as the rows were: a column selection comes out in Fortran order, whose sums differ in their last
        # bits, and a stage fitted before the selection existed must give the same probabilities bit for bit)
        x = np.ascontiguousarray(x[:, [FEATURE_NAMES.index(name) for name in self.feature_names]])
        x = np.where(np.isnan(x), self.means, x)
        z = ((x - self.means) / self.scales) @ self.weights + self.bias
        return 1.0 / (1.0 + np.exp(-z))

    def describe(self) -> dict[str, float]:
        """Each feature's weight per one standard deviation (plain data, for the metadata)."""
        return {name: round(float(w), 4) for name, w in zip(self.feature_names, self.weights, strict=True)}

    def digest(self) -> bytes:
        """Bytes for the model's fingerprint."""
        arrays = (self.weights, self.means, self.scales)
        return (
            b"".join(np.ascontiguousarray(a).tobytes() for a in arrays)
            + repr((float(self.bias), self.feature_names)).encode()
        )


def fit_execution_ranker(
    features: NDArray[np.float64],
    lifted: NDArray[np.bool_],
    c: float = 1.0,
    names: tuple[str, ...] = FEATURE_NAMES,
) -> ExecutionRanker:
    """Logistic regression (L2, inverse strength ``c``) of ``lifted`` on the standardised columns ``names`` of
    ``features`` (n, len(:data:`FEATURE_NAMES`)), a missing value filled with its column's mean; ``ValueError`` with
    one outcome only or a column never measured."""
    from sklearn.linear_model import LogisticRegression  # (training only: the service never fits)

    names = tuple(n for n in FEATURE_NAMES if n in names)
    x = np.asarray(features, dtype=np.float64).reshape(-1, len(FEATURE_NAMES))
    x = np.ascontiguousarray(x[:, [FEATURE_NAMES.index(name) for name in names]])  # (C order: see probability)
    labels = np.asarray(lifted, dtype=bool).reshape(-1)
    if labels.size != x.shape[0]:
        raise ValueError(f"{labels.size} outcomes for {x.shape[0]} candidates")
    if labels.all() or not labels.any():
        raise ValueError("the execution stage needs lifted and failed trials to learn from")
    measured = ~np.isnan(x)
    if not measured.any(axis=0).all():
        never = [n for n, m in zip(names, measured.any(axis=0), strict=True) if not m]
        raise ValueError(f"the trials never measured {', '.join(never)}")
    means = np.nanmean(x, axis=0)
    filled = np.where(measured, x, means)
    scales = filled.std(axis=0)
    scales = np.where(scales > 1e-12, scales, 1.0)
    fitted = LogisticRegression(C=c, max_iter=1000).fit((filled - means) / scales, labels)
    return ExecutionRanker(
        weights=fitted.coef_[0].astype(np.float64),
        bias=float(fitted.intercept_[0]),
        means=means,
        scales=scales,
        feature_names=names,
    )
