"""The ranking's choices, made inside training on out-of-fold detections: the blend weight and the calibration.

Grouped k-fold over the training images (``TrainingConfig.ranking_folds``, 3 by default) — by object when every
image names one, so no object is both fitted and scored — refits the model (forest and scorer, on the features the
full model selected) on the other folds' rows, then runs its search on each held-out image, exactly as detection
will on a new frame: the first step's candidates with their log-odds, the forest's probability of each, and whether
each is right (the rectangle metric against the image's positives). On those out-of-fold candidates:

* **blend weight** w: each image's candidates are ranked by (1 − w)·forest + w·σ(first-step log-odds) for each w
  of ``WEIGHT_GRID``; the weight with the best mean reciprocal rank of the first right candidate is kept (ties to
  the smaller weight, the thesis's ranking being w = 0). The reciprocal rank counts a right grasp second as half
  a right one first, so it tells weights apart on a few dozen images where top-1 alone ties or flips on one image;
  the top-1 rate of each weight is recorded beside it;
* **calibration** (:mod:`app.core.calibration`): Platt's logistic curve (or isotonic regression) of "right" on
  that blended score over the grasps a detection would return — each image's top ``CALIBRATION_TOP_K`` after
  thinning — so that the reported probability is a frequency over the grasps a robot is handed.

* **second stage** (``TrainingConfig.geometric_ranking``, :mod:`app.core.geometric_ranking`): a logistic model of
  "right" on the blended score (at the chosen weight) and each candidate's pad-band geometry against the object
  (:mod:`app.core.strip_profile`), over each image's best ``SECOND_STAGE_TOP`` out-of-fold candidates by the blend
  whose outcome is known; the calibration is then fitted on the second stage's scores instead of the blend's.

Images whose labels are a robot's trials (:attr:`GraspSample.trial_labels`) label only the rectangles tried, so a
right grasp that was never tried would count as wrong: they are left out of the blend weight and the calibration,
and so are a synthetic engine's frames (:attr:`GraspSample.synthetic`, labelled only where contacts were sampled).
The second stage takes them, but only their candidates that match a tried rectangle (a lifted try: right; a failed
one: wrong; the rectangle metric): what a robot's trials teach about geometry (a grasp off the middle slips, one
wider than the object misses) is what it is for. Without the second stage they are left out of the study
altogether, as before it; their rows train every fold's model either way.

The candidates are the held-out model's own: an earlier version scored the training rows' search candidates, which
the full model's search had produced with those images in its training set, and its probabilities came out too high
on the outer folds' best grasps (run rank5_corn of ``reports/studies``). Nothing here sees an image outside
the training set, so an outer cross-validation that trains the whole recipe per fold measures these choices honestly
(nested). The selection of features is the full model's: it saw the held-out images' rows, a mild optimism the
calibration can carry; five folds with a selection each took most of the default model's training time (the study's
own seconds are in each model's metadata).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from joblib import Parallel, delayed
from numpy.typing import NDArray
from sklearn.model_selection import GroupKFold

from app.core.calibration import ProbabilityCalibration, fit_calibration
from app.core.detection import ranking_probability, thin
from app.core.detector import DetectorConfig, GraspDetector
from app.core.geometric_ranking import GeometricRanker, fit_geometric_ranker
from app.core.metrics import CORNELL_METRIC
from app.core.rectangles import rectangles_to_array
from app.core.strip_profile import strip_profiles
from app.datasets.sample import GraspSample
from app.errors import NoObjectFound
from app.training.labelled_features import LabelledFeatures

if TYPE_CHECKING:
    from app.training.train import TrainingConfig

logger = logging.getLogger(__name__)
WEIGHT_GRID: tuple[float, ...] = (0.0, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5)
CALIBRATION_TOP_K = 5
#: The second stage learns from each image's best candidates by the blend: it re-ranks the top, where the choice
#: is made, and the many plainly wrong candidates below would teach it little but how to tell those apart.
SECOND_STAGE_TOP = 20


@dataclass(frozen=True, eq=False)
class ImageCandidates:
    """One held-out image's candidates under the model that did not see it: rectangles (n, 5), first-step
    log-odds, forest probability, whether each is right, and the fold that scored them; ``geometry`` (n, k) their
    pad-band features (:mod:`app.core.strip_profile`) when the second stage is studied; ``known`` (n,) whether each
    one's outcome is known (every candidate of a human-labelled image; of a robot's trials, those matching a try);
    ``trials`` whether the image's labels are a robot's trials."""

    sample_id: str
    params: NDArray[np.float64]
    first_step: NDArray[np.float64]
    forest: NDArray[np.float64]
    correct: NDArray[np.bool_]
    fold: int
    geometry: NDArray[np.float64] | None = None
    known: NDArray[np.bool_] | None = None
    trials: bool = False


@dataclass(frozen=True, eq=False)
class RankingChoice:
    """What the out-of-fold study chose, and the evidence.

    Attributes:
        first_step_weight: the blend weight kept.
        calibration: the map from the blended score to a probability.
        top1_by_weight: share of scored images whose top candidate is right, per weight of the grid.
        mrr_by_weight: mean reciprocal rank of the first right candidate, per weight (what chooses it).
        images: held-out images scored; grasps: returned grasps the calibration was fitted on.
        folds: folds used; grouped_by: ``object`` or ``image``; seconds: wall time of the study.
        geometric_ranker: the second stage, when studied; second_stage: its evidence (plain data).
    """

    first_step_weight: float
    calibration: ProbabilityCalibration
    top1_by_weight: dict[float, float]
    mrr_by_weight: dict[float, float]
    images: int
    grasps: int
    folds: int
    grouped_by: str
    seconds: float
    geometric_ranker: GeometricRanker | None = None
    second_stage: dict | None = None

    def summary(self) -> dict:
        """Plain data for the model's metadata."""
        return {
            "first_step_weight": self.first_step_weight,
            "top1_by_weight": {f"{w:g}": round(v, 4) for w, v in self.top1_by_weight.items()},
            "mrr_by_weight": {f"{w:g}": round(v, 4) for w, v in self.mrr_by_weight.items()},
            "images": self.images,
            "calibration_grasps": self.grasps,
            "folds": self.folds,
            "grouped_by": self.grouped_by,
            "calibration_breakpoints": int(self.calibration.scores.size),
            "seconds": round(self.seconds, 1),
            **({} if self.second_stage is None else {"second_stage": self.second_stage}),
        }


def out_of_fold(
    rows: LabelledFeatures,
    samples: Sequence[GraspSample],
    config: TrainingConfig,
    folds: int,
    columns: NDArray[np.intp] | None = None,
    geometry: bool = False,
) -> tuple[list[ImageCandidates], int, str]:
    """Each sample's candidates scored by a model fitted without its fold (see the module docstring); also returns
    the folds used and how images were grouped. ``rows`` are the training rows of ``samples`` (and of their
    augmented copies, which share their sample ids); ``columns``, when given, are the features every fold's forest
    reads (the full model's selection), instead of a selection per fold; ``geometry``: with each candidate's
    pad-band features."""
    from app.training.train import fit_model, training_detector_config  # train imports this module

    by_object = all(s.object_id for s in samples)
    group_of = {s.sample_id: (s.object_id if by_object else s.sample_id) for s in samples}
    groups = np.array([group_of[s.sample_id] for s in samples])
    folds = min(folds, len(np.unique(groups)))
    row_groups = np.array([group_of.get(sid, sid) for sid in rows.sample_ids.tolist()])
    scored: list[ImageCandidates] = []
    for fold, (_, test) in enumerate(GroupKFold(folds).split(np.zeros(len(samples)), groups=groups)):
        held_out = set(groups[test].tolist())
        train_rows = ~np.isin(row_groups, list(held_out))
        if len(np.unique(rows.labels[train_rows])) < 2:
            continue
        model = fit_model(rows.subset(train_rows), config, columns)
        detector = GraspDetector(model, training_detector_config(config, "ranking study"))
        # The held-out images side by side on this machine's threads, each on its own: the same as one at a time.
        found = Parallel(n_jobs=config.n_jobs, require="sharedmem")(
            delayed(_held_out_candidates)(detector, samples[index], fold, geometry) for index in test
        )
        scored += [image for image in found if image is not None]
    return scored, folds, "object" if by_object else "image"


def _held_out_candidates(
    detector: GraspDetector, sample: GraspSample, fold: int, geometry: bool = False
) -> ImageCandidates | None:
    """``sample``'s candidates under ``detector`` (a model that did not see it), or ``None`` when it finds no
    object; ``geometry``: with their pad-band features and which outcomes are known."""
    try:
        candidates, forest, foreground = detector.scored_candidates(sample.frame)
    except NoObjectFound:
        return None
    truths = rectangles_to_array(sample.positives)
    correct = CORNELL_METRIC.match_matrix(candidates.params, truths).any(axis=1)
    if not geometry:
        return ImageCandidates(sample.sample_id, candidates.params, candidates.scores, forest, correct, fold)
    shape = detector.ranking_shape(sample.frame, foreground)[1]
    features = strip_profiles(shape, candidates.params).features
    known = np.ones(correct.shape, bool)
    if sample.partial_labels:
        failed = rectangles_to_array(sample.negatives)
        tried_and_failed = CORNELL_METRIC.match_matrix(candidates.params, failed).any(axis=1) if len(failed) else False
        known = correct | tried_and_failed
    return ImageCandidates(
        sample.sample_id,
        candidates.params,
        candidates.scores,
        forest,
        correct,
        fold,
        geometry=features,
        known=known,
        trials=sample.partial_labels,
    )


def _ranked_correct(image: ImageCandidates, weight: float) -> NDArray[np.bool_]:
    score = ranking_probability(image.forest, image.first_step, weight)
    return image.correct[np.lexsort((-image.first_step, -score))]  # ties to the first step's order


def top1_rate(images: Sequence[ImageCandidates], weight: float) -> float:
    """Share of images whose best candidate under ``weight`` is right."""
    return float(np.mean([_ranked_correct(i, weight)[0] for i in images])) if images else 0.0


def reciprocal_rank(images: Sequence[ImageCandidates], weight: float) -> float:
    """Mean over images of 1 / the rank of the first right candidate under ``weight`` (0 when none is right)."""
    ranks = []
    for image in images:
        right = np.flatnonzero(_ranked_correct(image, weight))
        ranks.append(1.0 / (right[0] + 1) if right.size else 0.0)
    return float(np.mean(ranks)) if ranks else 0.0


def ranking_scores(image: ImageCandidates, weight: float, ranker: GeometricRanker | None = None) -> NDArray[np.float64]:
    """(n,) the image's ranking scores: the blend at ``weight``, through the second stage when given."""
    score = ranking_probability(image.forest, image.first_step, weight)
    if ranker is None:
        return score
    assert image.geometry is not None
    return ranker.score(score, image.geometry)


def returned_grasps(
    images: Sequence[ImageCandidates],
    weight: float,
    top_k: int = CALIBRATION_TOP_K,
    ranker: GeometricRanker | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The ranking scores and outcomes of each image's top ``top_k`` candidates after the detector's thinning."""
    config = DetectorConfig()
    scores, outcomes = [], []
    for image in images:
        score = ranking_scores(image, weight, ranker)
        order = np.lexsort((-image.first_step, -score))
        kept = thin(image.params, order, config.nms_distance_px, config.nms_angle_deg, top_k)
        scores.append(score[kept])
        outcomes.append(image.correct[kept])
    return np.concatenate(scores), np.concatenate(outcomes)


def choose_ranking(
    rows: LabelledFeatures,
    samples: Sequence[GraspSample],
    config: TrainingConfig,
    folds: int,
    fixed_weight: float | None = None,
    columns: NDArray[np.intp] | None = None,
) -> RankingChoice | None:
    """The blend weight (``fixed_weight`` when given) and the calibration, from out-of-fold detections (see the
    module docstring; ``columns`` as :func:`out_of_fold` takes them); ``None`` when nothing could be scored (too few
    images or groups)."""
    start = time.perf_counter()
    geometry = config.geometric_ranking
    # A robot's trials label only what it tried: there, a right grasp it never tried would count as wrong (they
    # teach the second stage through the tries alone).
    if not geometry:
        samples = [s for s in samples if not s.partial_labels]
    if not any(not s.partial_labels for s in samples):
        return None
    scored, used_folds, grouped_by = out_of_fold(rows, samples, config, folds, columns, geometry=geometry)
    images = [i for i in scored if not i.trials]
    if not images:
        return None
    grid = WEIGHT_GRID if fixed_weight is None else (fixed_weight,)
    rates = {w: top1_rate(images, w) for w in grid}
    mrr = {w: reciprocal_rank(images, w) for w in grid}
    weight = max(grid, key=lambda w: (mrr[w], -w))
    ranker, second_stage = None, None
    if geometry:
        ranker, second_stage = _second_stage(scored, weight)
    scores, outcomes = returned_grasps(images, weight, ranker=ranker)
    if scores.size < 2:
        return None
    choice = RankingChoice(
        first_step_weight=weight,
        geometric_ranker=ranker,
        second_stage=second_stage,
        calibration=fit_calibration(scores, outcomes, config.calibration),
        top1_by_weight=rates,
        mrr_by_weight=mrr,
        images=len(images),
        grasps=int(scores.size),
        folds=used_folds,
        grouped_by=grouped_by,
        seconds=time.perf_counter() - start,
    )
    logger.info("ranking study: %s", choice.summary())
    return choice


def _second_stage(images: Sequence[ImageCandidates], weight: float) -> tuple[GeometricRanker | None, dict]:
    """The second stage fitted on the known out-of-fold candidates among each image's best ``SECOND_STAGE_TOP`` by
    the blend at ``weight``, and its evidence: how many candidates of how many images, and the top-1 of the
    human-labelled images and the share of partially labelled images whose top known candidate is right, with and
    without it. Those figures are in-sample for the second stage's few weights; the outer cross-validation measures
    it honestly."""
    blended, geometry, correct = [], [], []
    for image in images:
        assert image.geometry is not None and image.known is not None
        score = ranking_probability(image.forest, image.first_step, weight)
        top = np.zeros(score.shape, bool)
        top[np.lexsort((-image.first_step, -score))[:SECOND_STAGE_TOP]] = True
        keep = image.known & top
        blended.append(score[keep])
        geometry.append(image.geometry[keep])
        correct.append(image.correct[keep])
    labels = np.concatenate(correct)
    evidence: dict = {"candidates": int(labels.size), "right": int(labels.sum()), "images": len(images)}
    try:
        ranker = fit_geometric_ranker(np.concatenate(blended), np.concatenate(geometry), labels)
    except ValueError as error:
        return None, {**evidence, "fitted": False, "why": str(error)}

    def top1(subset: list[ImageCandidates], with_ranker: bool) -> float | None:
        firsts = []
        for image in subset:
            known = np.flatnonzero(image.known)
            if known.size == 0:
                continue
            score = ranking_scores(image, weight, ranker if with_ranker else None)[known]
            first = known[np.lexsort((-image.first_step[known], -score))[0]]
            firsts.append(bool(image.correct[first]))
        return round(float(np.mean(firsts)), 4) if firsts else None

    labelled = [i for i in images if not i.trials]
    trials = [i for i in images if i.trials]
    evidence.update(
        fitted=True,
        weights=dict(zip(("log_odds", *ranker.feature_names), np.round(ranker.weights, 4).tolist(), strict=True)),
        bias=round(ranker.bias, 4),
        labelled_top1={"blend": top1(labelled, False), "second_stage": top1(labelled, True)},
        trials_top1_known={"blend": top1(trials, False), "second_stage": top1(trials, True)},
        trial_images=len(trials),
    )
    return ranker, evidence
