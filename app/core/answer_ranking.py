"""The answer re-ranker: which of the service's first few distinct answers a robot should execute, learnt from a
robot executing each of them from the same table state.

The execution stage (:mod:`app.core.execution_ranking`) orders each object's executable candidates, and the objects
by their best; its weights were fitted on one try per table state, so they learnt what makes one state easier than
another as much as what makes one grasp better than another on the same state. Executing each of the service's
first answers from one saved state (``studies/state_candidates.py``: the service asked again with its earlier
answers as ``exclude``, as a robot asks after a failure) measures the second directly: on the collection tables,
some later answer lifted in most of the states where the first failed. The re-ranker reads what every answer
carries — the execution stage's and the forest's probabilities, the ranking score and the checks in metres — in
one logistic model of "lifted and held":

    P(lifted) = σ(bias + Σ wₖ · (featureₖ − meanₖ) / scaleₖ),  features :data:`FEATURE_NAMES`

fitted on those executions (``studies/fit_answer_reranker.py``; collection seeds only, never those that then
measure it). It re-orders only what it was fitted on: the first :attr:`AnswerRanker.answers` answers the service
would give one after another. The detector computes them in the one request: for each object, its candidates
matching an earlier answer by the rectangle metric (:data:`app.core.metrics.CORNELL_METRIC`, as ``exclude``
matches) dropped, the rest thinned, checked and ordered as a request does, the best the next answer
(:attr:`app.core.detection.DetectedObject.answers`); the objects' answers merged in the service's order
(:attr:`app.core.detection.Grasp.order_score`), up to the first whose ``probability`` is under the floor of the
robot that executed them (:attr:`AnswerRanker.min_probability`: it refused that one and asked no more, so none
was fitted on). An earlier answer of one object is not matched against another object's candidates (objects do
not overlap), and the split of touching objects that a request makes when nothing else is executable is not
modelled: a robot's later answers can come from it where the successive answers here have ended. A missing check
reads as its mean; the clearances are clipped as the execution stage clips them.

Off by default (``GRASP_ANSWER_RERANKER`` unset): its study did not adopt it (``reports/studies/state_candidates/``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.core.execution_ranking import CLEARANCE_CLIP_M, validate_logistic
from app.core.grasp_checks import GraspCheck

#: What the re-ranker reads of each answer, in this order: three of the answer's own estimates, then its checks.
FEATURE_NAMES: tuple[str, ...] = (
    "execution_probability",
    "probability",
    "ranking_score",
    "width_m",
    "antipodal_deg",
    "centre_offset_m",
    "clearance_m",
    "finger_volume_clearance_m",
    "edge_margin_m",
    "across_offset_fraction",
)
_ESTIMATES = FEATURE_NAMES[:3]
_CLIPPED = ("clearance_m", "finger_volume_clearance_m")
#: How many first answers a re-ranker fitted on ``studies/state_candidates.py --answers 5`` re-orders.
ANSWERS = 5


def answer_features(
    estimates: tuple[float | None, float | None, float | None], check: GraspCheck | dict[str, Any] | None
) -> list[float]:
    """One answer's row: its (execution probability, probability, ranking score) and its checks (a
    :class:`GraspCheck`, or the API's ``checks`` object as a robot recorded it); NaN where one is missing."""
    row = [np.nan if value is None else float(value) for value in estimates]
    for name in FEATURE_NAMES[len(_ESTIMATES) :]:
        got = None if check is None else (check.get(name) if isinstance(check, dict) else getattr(check, name))
        value = np.nan if got is None else float(got)
        row.append(float(np.clip(value, -CLEARANCE_CLIP_M, CLEARANCE_CLIP_M)) if name in _CLIPPED else value)
    return row


@dataclass(eq=False)
class AnswerRanker:
    """A fitted re-ranker: ``weights`` and ``bias`` over the standardised :data:`FEATURE_NAMES` (``means``,
    ``scales``); it re-orders the first ``answers`` answers whose probability is at least ``min_probability``."""

    weights: NDArray[np.float64]
    bias: float
    means: NDArray[np.float64]
    scales: NDArray[np.float64]
    answers: int = ANSWERS
    min_probability: float = 0.0

    def __post_init__(self) -> None:
        validate_logistic(self, len(FEATURE_NAMES))
        if self.answers < 2:
            raise ValueError(f"a re-ranker re-orders at least 2 answers, got {self.answers}")
        if not 0.0 <= self.min_probability <= 1.0:
            raise ValueError(f"min_probability must be in [0, 1], got {self.min_probability}")

    @classmethod
    def from_json(cls, body: dict[str, Any]) -> AnswerRanker:
        """From what ``studies/fit_answer_reranker.py`` writes; ``ValueError`` when its features are not
        :data:`FEATURE_NAMES`."""
        if tuple(body.get("features", ())) != FEATURE_NAMES:
            raise ValueError(f"a re-ranker must read {FEATURE_NAMES}, this one reads {body.get('features')}")
        return cls(
            weights=np.asarray(body["weights"], dtype=np.float64),
            bias=float(body["bias"]),
            means=np.asarray(body["means"], dtype=np.float64),
            scales=np.asarray(body["scales"], dtype=np.float64),
            answers=int(body.get("answers", ANSWERS)),
            min_probability=float(body.get("min_probability", 0.0)),
        )

    @classmethod
    def load(cls, path: Path) -> AnswerRanker:
        """From a JSON file (see :meth:`from_json`); ``ValueError`` naming the file when it cannot be read."""
        try:
            return cls.from_json(json.loads(Path(path).read_text()))
        except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as error:
            raise ValueError(f"cannot read an answer re-ranker from {path}: {error}") from error

    def probability(self, rows: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n,) P(lifted) for rows (n, len(:data:`FEATURE_NAMES`)) of :func:`answer_features`."""
        x = np.asarray(rows, dtype=np.float64).reshape(-1, len(FEATURE_NAMES))
        x = np.where(np.isnan(x), self.means, x)
        z = ((x - self.means) / self.scales) @ self.weights + self.bias
        return 1.0 / (1.0 + np.exp(-z))
