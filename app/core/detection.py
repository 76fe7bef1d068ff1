"""What a detection returns: ranked grasps, per object, and how they were found; and how grasps are ranked.

The ranking score of a candidate is the weighted forest's probability blended with the first step's own
probability σ(log-odds): (1 − w)·forest + w·σ(s) (:func:`ranking_probability`). The two models judge a rectangle
differently — the forest from all 2110+ features, the first step from its strip histograms alone — and a little of
the second's vote can fix some of the first's ranking errors; w is chosen inside training on out-of-fold candidates
(:mod:`app.training.ranking_oof`), w = 0 ranks by the forest alone, as the thesis does. A grasp's ``probability``
is its ranking score through the model's calibration (:mod:`app.core.calibration`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from app.core.features.maps import Region
from app.core.foreground import ForegroundSource
from app.core.grasp_checks import GraspCheck
from app.core.rectangles import GraspRectangle, angle_difference
from app.core.scale import ScaleEstimate
from app.core.sizes import SizePlan

#: Why the detector split a detection's objects where they touch on its own (see :attr:`Detection.touching_split`).
SplitReason = Literal["fallback", "past_reach"]
#: What a request's ``avoid`` discs did (see :attr:`Detection.avoid`).
AvoidOutcome = Literal["applied", "dropped"]
#: Whether a detection's objects were split where they touch (see :attr:`Detection.touching_split`).
TouchingSplit = Literal["none", "requested", "fallback", "fallback_unused", "past_reach", "past_reach_unused"]


@dataclass(frozen=True)
class Grasp:
    """A ranked grasp: the rectangle; the probability that it holds (the ranking score through the model's
    calibration, or the ranking score itself for a model without one); the ranking score (see the module
    docstring); the forest's own probability; the first step's log-odds; the rectangle moved onto the object's
    middle along its closing axis (``recentred``, what a gripper should execute) and its geometric checks
    (:mod:`app.core.grasp_checks`; ``None`` for a detection that did not check); ``execution_probability`` the
    execution stage's P(lifted) (:mod:`app.core.execution_ranking`; ``None`` where it did not rank);
    ``answer_probability`` the answer re-ranker's P(lifted) (:mod:`app.core.answer_ranking`; ``None`` for a grasp
    it did not re-order)."""

    rectangle: GraspRectangle
    probability: float
    forest_probability: float
    first_step_score: float
    ranking_score: float
    recentred: GraspRectangle | None = None
    check: GraspCheck | None = None
    execution_probability: float | None = None
    answer_probability: float | None = None

    @property
    def order_score(self) -> float:
        """What the grasps are ordered by: the execution stage's probability where it ranked them, else the
        ranking score."""
        return self.ranking_score if self.execution_probability is None else self.execution_probability

    @property
    def executed(self) -> GraspRectangle:
        """The rectangle to execute: the re-centred one when there is one."""
        return self.recentred if self.recentred is not None else self.rectangle

    def __post_init__(self) -> None:
        for name in ("probability", "forest_probability", "ranking_score"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        for name in ("execution_probability", "answer_probability"):
            value = getattr(self, name)
            if value is not None and not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {value}")


def _check_ranked(grasps: tuple[Grasp, ...]) -> None:
    if not grasps:
        raise ValueError("a detection holds at least one grasp")
    staged = [g.execution_probability is not None for g in grasps]
    if any(staged) and not all(staged):
        raise ValueError("the execution stage ranks all of an object's grasps or none")
    # The answer re-ranker's grasps come first, by its probability; the rest after them, by the order score.
    reranked = [g.answer_probability for g in grasps if g.answer_probability is not None]
    if any(g.answer_probability is None for g in grasps[: len(reranked)]):
        raise ValueError("the answer re-ranker's grasps come before the others")
    scores = [g.order_score for g in grasps[len(reranked) :]]
    if reranked != sorted(reranked, reverse=True) or scores != sorted(scores, reverse=True):
        raise ValueError("grasps must be ordered best first")


@dataclass(frozen=True, eq=False)
class DetectedObject:
    """One object of the frame and its grasps.

    Attributes:
        label: 1 for the primary object (the largest, most central), 2, 3 … for the others.
        mask: (H, W) bool, the object's pixels in the frame.
        region: the searched region (frame pixels).
        grasps: its grasps after thinning, best first (at least one).
        candidates: the first step's survivors that the forest scored; evaluated: rectangles the first step scored.
        scale: the canonical-scale factor and where it came from.
        sizes: the searched sizes (canonical pixels) and where they came from.
        view_factor: the view's actual canonical pixels per frame pixel (the estimate's factor, to within the
            rounding of the resized crop): frame sizes are canonical sizes over it.
        checks_skipped: the geometric checks not made for its grasps, and why (check name → reason).
        checks_approach: the direction the checks bring the gripper in along (``support_normal``: top-down onto
            the table; ``optical_axis``; ``None`` when nothing was checked in metres).
        all_vetoed: every candidate checked was vetoed (its grasps are the best ones, each saying why).
        answers: with an answer re-ranker (:mod:`app.core.answer_ranking`), the object's first answers as a robot
            asking again with ``exclude`` would get them one after another, best first (empty otherwise).
    """

    label: int
    mask: NDArray[np.bool_]
    region: Region
    grasps: tuple[Grasp, ...]
    candidates: int
    evaluated: int
    scale: ScaleEstimate
    sizes: SizePlan
    view_factor: float = 1.0
    checks_skipped: dict[str, str] = field(default_factory=dict)
    checks_approach: str | None = None
    all_vetoed: bool = False
    answers: tuple[Grasp, ...] = ()

    def __post_init__(self) -> None:
        _check_ranked(self.grasps)

    @property
    def sizes_frame_px(self) -> NDArray[np.float64]:
        """The searched sizes (k, 2) in frame pixels."""
        return self.sizes.sizes_px / self.view_factor

    @property
    def best(self) -> Grasp:
        """The object's best grasp."""
        return self.grasps[0]


@dataclass(frozen=True)
class Detection:
    """A detection: the grasps of the object with the best grasp, best first (at least one), every object found,
    and how they were found.

    Attributes:
        grasps: ranked grasps after thinning, best first (those of ``objects[chosen]``).
        candidates: the first step's survivors that the forest scored (for that object).
        evaluated: rectangles the first step scored (for that object).
        region: the searched region of that object (frame pixels).
        foreground_source: where the object masks came from.
        used_depth: whether depth fed the features (False for an RGB-only frame).
        timings_ms: per-stage wall time, summed over the objects searched: foreground, view (canonical
            resampling), features (maps), step1, step2; and the total.
        scale: the canonical-scale factor of that object and where it came from.
        sizes: the searched sizes (canonical pixels) and where they came from.
        objects: every object searched, the primary first.
        touching_split: whether objects were split where they touch (:mod:`app.core.touching`): ``"none"``;
            ``"requested"`` (the request's ``separate_touching``); ``"fallback"``: every candidate of the unsplit
            objects was vetoed, and these grasps are the split objects'; ``"fallback_unused"``: the fallback ran
            but split nothing or found nothing executable either, and the unsplit answer stands; ``"past_reach"``
            and ``"past_reach_unused"`` the same, for a best grasp whose object reached past the edge checks' reach
            on both sides (``DetectorConfig.split_when_past_reach``).
        avoid: what the request's ``avoid`` discs did (:meth:`app.core.detector.GraspDetector.detect`): ``None``
            when it sent none; ``"applied"``: no grasp centred in them was answered; ``"dropped"``: nothing
            executable lay outside them, and the answer is the one without them.
    """

    grasps: tuple[Grasp, ...]
    candidates: int
    evaluated: int
    region: Region
    foreground_source: ForegroundSource
    used_depth: bool
    timings_ms: dict[str, float]
    scale: ScaleEstimate | None = None
    sizes: SizePlan | None = None
    objects: tuple[DetectedObject, ...] = field(default=())
    touching_split: TouchingSplit = "none"
    avoid: AvoidOutcome | None = None

    def __post_init__(self) -> None:
        _check_ranked(self.grasps)

    @property
    def best(self) -> Grasp:
        """The highest-ranked grasp."""
        return self.grasps[0]

    @property
    def chosen_object(self) -> DetectedObject | None:
        """The object whose grasps these are (``None`` for a detection built without objects)."""
        return next((o for o in self.objects if o.grasps is self.grasps), None)


def thin(
    params: NDArray[np.float64], order: NDArray[np.intp], distance_px: float, angle_deg: float, limit: int | None = None
) -> list[int]:
    """Greedy suppression in ``order``: drop a rectangle near (centre and angle) one already kept; stop once
    ``limit`` are kept."""
    kept: list[int] = []
    for index in order:
        if limit is not None and len(kept) >= limit:
            break
        if kept:
            others = params[kept]
            near = np.hypot(others[:, 0] - params[index, 0], others[:, 1] - params[index, 1]) < distance_px
            aligned = np.degrees(angle_difference(others[:, 2], params[index, 2])) < angle_deg
            if (near & aligned).any():
                continue
        kept.append(int(index))
    return kept


def ranking_probability(
    forest: NDArray[np.float64], first_step_log_odds: NDArray[np.float64], first_step_weight: float
) -> NDArray[np.float64]:
    """(1 − w) · forest probability + w · σ(first-step log-odds), per candidate; the forest's own bits at w = 0."""
    if first_step_weight == 0.0:
        return forest
    first_step = 0.5 * (1.0 + np.tanh(0.5 * first_step_log_odds))  # σ(s), without overflow for large |s|
    return (1.0 - first_step_weight) * forest + first_step_weight * first_step
