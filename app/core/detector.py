"""One RGB-D frame in, ranked grasp rectangles out: foreground → canonical view → maps → first step → forest.

1. **foreground** (:mod:`app.core.foreground`) in the frame;
2. **canonical view** (:mod:`app.core.scale`, :mod:`app.core.canonical`): the object's neighbourhood resampled
   to the scale the model was trained at (the identity when the frame is already at it), and the **sizes** to
   search there (:mod:`app.core.sizes`: the training labels', or the request's gripper's); the search region is the
   object's bounding box grown by the largest searched rectangle's half diagonal, so every candidate lies in the
   maps. Everything below runs in the view; the grasps are mapped back to frame pixels at the end;
3. **maps** of that region only (:mod:`app.core.features.maps`);
4. **first step** (:mod:`app.core.search`): the linear scorer over every grid rectangle, top ``top_k`` after cell
   non-maximum suppression;
5. **second step**: full feature vectors of those candidates and the weighted forest's probability, blended with
   the first step's own probability σ(log-odds) (``first_step_weight``, below), and — for a model that learnt one
   — the blend and each rectangle's geometry against the object in the learnt second stage
   (:mod:`app.core.geometric_ranking`), ranked; the returned grasps are thinned so no two are within
   ``nms_distance_px`` and ``nms_angle_deg`` of each other;
6. **checks** (:mod:`app.core.grasp_checks`): each returned grasp is re-centred on the object along its closing
   axis and checked in metres (clearance, width, centring, neighbours); with a gripper, a grasp it cannot execute
   is vetoed and the next one ranked takes its place; with ``square_to_outline``, each executable one is then
   squared to the object's outline where that brings its contacts nearer square on (:mod:`app.core.squaring`).

With several objects in the frame (``Foreground.labels``) up to ``max_objects`` of them are searched, each in
its own view at its own scale; the detection's grasps are those of the object with the best-ranked grasp (among
the objects with a grasp the gripper can execute, when any has one), and every object's best grasp is reported
beside them (:class:`app.core.detection.DetectedObject`). The result types
and the ranking are in :mod:`app.core.detection`.

**Excluded rectangles** (``exclude``: grasps a robot already tried on this scene, and failed): a candidate that is
the same grasp as one of them by the rectangle metric (:data:`app.core.metrics.CORNELL_METRIC`: closing axes within
30°, IoU ≥ 0.25, frame pixels) is never returned, so that asking again about an unchanged scene does not answer the
grasp that just failed. An object none of whose candidates is left is passed over.

**Avoided discs** (``avoid``: places a robot wants grasped last, e.g. around the grasps it failed at on a cluttered
table, so that it tries the other objects first): candidates centred inside a disc (frame pixels) are dropped as
excluded ones are, and the search is run again without the discs when that leaves nothing, or nothing a gripper
can execute; ``Detection.avoid`` says which answer stands. A preference, not a veto: the last object on a table is
answered even where the robot failed before.

**Touching objects, split when nothing else is executable** (``DetectorConfig.split_when_all_vetoed``): objects
that touch are one blob to the foreground, and two of them together are often wider than the gripper opens, or
hold a finger's volume. When a gripper's checks veto every candidate of every object searched, the blobs are split where
their depth jumps (:mod:`app.core.touching`, the request option ``separate_touching`` applied after the fact) and
searched again; the split's answer is used only when it has an executable grasp, so every other answer is the
same as without the fallback. ``Detection.touching_split`` says which happened. On by default since its study
(``reports/studies/split_fallback/``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from itertools import takewhile

import cv2
import numpy as np
from numpy.typing import NDArray

from app.core.answer_ranking import AnswerRanker, answer_features
from app.core.budget import NO_DEADLINE, Deadline
from app.core.canonical import CanonicalView, canonical_view
from app.core.depth_cues import DepthCues, depth_cues
from app.core.detection import (
    DetectedObject,
    Detection,
    Grasp,
    SplitReason,
    TouchingSplit,
    ranking_probability,
    thin,
)
from app.core.execution_ranking import POOL, ExecutionRanker, execution_features
from app.core.features.extract import extract
from app.core.features.maps import FrameMaps, Region, frame_maps
from app.core.foreground import Foreground, ForegroundConfig, find_foreground, is_legacy
from app.core.grasp_checks import CheckConfig, GraspCheck, GraspChecker
from app.core.grasp_model import GraspModel
from app.core.gripper import Gripper
from app.core.metrics import CORNELL_METRIC
from app.core.nudge import NudgeConfig, inside, keep_better, nudges
from app.core.plate_edge import EDGE_REACH_M
from app.core.rectangles import GraspRectangle
from app.core.rgbd import CameraIntrinsics, RGBDFrame
from app.core.scale import ScaleConfig, ScaleEstimate, estimate_scale
from app.core.search import Candidates, SearchConfig, first_step
from app.core.sizes import SizePlan, gripper_sizes, within_gripper
from app.core.squaring import squared_checks
from app.core.strip_profile import ObjectShape, strip_profiles
from app.core.touching import separate_touching as split_touching
from app.errors import NoObjectFound, TimeBudgetExceeded

#: View pixels beyond the search region that the crop keeps, for the maps' filter windows.
CROP_PAD_PX = 8
#: How far (metres) short of the edge checks' reach an edge margin still counts as reaching it (float rounding).
PAST_REACH_TOLERANCE_M = 0.001


@dataclass(frozen=True)
class DetectorConfig:
    """Detection parameters: the first step's, how much its probability weighs in the ranking
    (:mod:`app.core.detection`; ``None``: the weight the model's training chose), how the returned grasps are
    thinned, and how many objects are searched at most; ``scale`` and ``foreground`` override the model's canonical
    scale and foreground cues (``None``: the model's); ``nudge``: the local search after the ranking
    (:mod:`app.core.nudge`; off by default; when on, the ranked candidates include the nudges that replaced their
    parents); ``checks``: the geometric checks' constants; ``geometric_ranking``: use the model's learnt second
    stage when it has one (False ranks by the blended score, as models before it did); ``execution_ranking``: let
    the model's execution stage (:mod:`app.core.execution_ranking`) re-order the best executable candidates when
    there are a gripper and metres (False: the forest's ranking, as models before it); ``split_when_all_vetoed``:
    with a gripper, when every candidate of every object searched is vetoed, split the objects where they touch
    (:mod:`app.core.touching`) and search again (see :meth:`GraspDetector._split_and_search`);
    ``split_when_past_reach``: the same when the best grasp's object reaches past the edge checks' reach on both
    sides (see :meth:`GraspDetector._split_reason`); ``piece_centres``: with a gripper and metres, measure each
    candidate's centre offset from the top of the piece of its object's blob under its centre, the blob cut where
    touching objects meet (:func:`object_pieces`; on by default since ``reports/studies/piece_centres/``);
    ``square_to_outline``: with a gripper and metres, square each executable candidate to the object's outline
    before the execution stage orders them (:mod:`app.core.squaring`; off by default until its study,
    ``reports/studies/square_to_outline/``); ``answer_ranker``: with a gripper, let
    this re-ranker (:mod:`app.core.answer_ranking`) re-order the first answers the execution stage ordered
    (``None``: off)."""

    search: SearchConfig = field(default_factory=SearchConfig)
    nms_distance_px: float = 10.0
    nms_angle_deg: float = 20.0
    first_step_weight: float | None = None
    scale: ScaleConfig | None = None
    foreground: ForegroundConfig | None = None
    max_objects: int = 3
    nudge: NudgeConfig = field(default_factory=NudgeConfig)
    checks: CheckConfig = field(default_factory=CheckConfig)
    geometric_ranking: bool = True
    execution_ranking: bool = True
    split_when_all_vetoed: bool = True
    split_when_past_reach: bool = False
    piece_centres: bool = True
    square_to_outline: bool = False
    answer_ranker: AnswerRanker | None = None

    def __post_init__(self) -> None:
        if self.first_step_weight is not None and not 0.0 <= self.first_step_weight <= 1.0:
            raise ValueError(f"first_step_weight must be in [0, 1], got {self.first_step_weight}")
        if self.max_objects < 1:
            raise ValueError(f"max_objects must be at least 1, got {self.max_objects}")

    def describe(self) -> str:
        """One line for reports."""
        weight = "the model's" if self.first_step_weight is None else f"{self.first_step_weight:g}"
        scale = "the model's" if self.scale is None else self.scale.mode
        quota = ", candidates shared out among the openings" if self.search.per_opening else ""
        nudged = f", the best {self.nudge.top} nudged" if self.nudge.top else ""
        return (
            f"search every {self.search.angle_step_deg:g}°{quota}, first-step weight in the ranking {weight}, "
            f"scale {scale}{nudged}"
        )


class GraspDetector:
    """Runs a :class:`GraspModel` on frames (stateless between calls; safe to share)."""

    def __init__(self, model: GraspModel, config: DetectorConfig | None = None) -> None:
        self.model = model
        self.config = config or DetectorConfig()
        chosen = self.config.first_step_weight
        self.first_step_weight = model.first_step_weight if chosen is None else chosen
        self.scale_config = self.config.scale if self.config.scale is not None else model.scale
        self.foreground_config = self.config.foreground if self.config.foreground is not None else model.foreground
        # The calibration was fitted on the model's own blend; another weight's scores are reported uncalibrated.
        self.calibration = model.calibration if self.first_step_weight == model.first_step_weight else None
        self.label_sizes = SizePlan(model.label_sizes_px, "labels")

    @property
    def sizes_px(self) -> NDArray[np.float64]:
        """The sizes searched without a gripper (canonical pixels)."""
        return self.label_sizes.sizes_px

    def warm_up(self) -> float:
        """Run one detection on a small synthetic frame, so that the compiled kernels (:mod:`app.core.compiled`)
        are compiled or loaded from their cache before the first real request; returns the seconds it took."""
        start = time.perf_counter()
        h, w = 160, 200
        rgb = np.full((h, w, 3), 200, dtype=np.uint8)
        depth = np.full((h, w), 0.8, dtype=np.float32)
        rgb[60:100, 70:130] = (40, 60, 160)
        depth[60:100, 70:130] = 0.76  # a 4 cm box on a table
        frame = RGBDFrame(rgb=rgb, depth_m=depth, intrinsics=CameraIntrinsics(fx=250.0, fy=250.0, cx=w / 2, cy=h / 2))
        self.detect(frame, top_k=1)  # the whole path, second step included
        return time.perf_counter() - start

    def depth_cues(self, depth_m: NDArray[np.float32], intrinsics: CameraIntrinsics | None) -> DepthCues:
        """The depth-only cues of this detector's automatic foreground (:mod:`app.core.depth_cues`) for a frame
        whose depth will be ``depth_m`` (:func:`app.core.rgbd.clean_depth`'s result) and camera ``intrinsics``: for
        :meth:`detect` to take, found before the frame is whole (the service finds them while the colour image
        decodes)."""
        return depth_cues(depth_m, intrinsics, legacy=is_legacy(self.foreground_config))

    def size_plan(self, view: CanonicalView, depth_m: float | None, gripper: Gripper | None) -> SizePlan:
        """The sizes to search in ``view`` for an object at camera z ``depth_m``: the gripper's when it can be
        converted to pixels (the view has intrinsics and the object depth), else the labels' (:mod:`app.core.sizes`)."""
        if gripper is None:
            return self.label_sizes
        intrinsics = view.frame.intrinsics
        if intrinsics is None or depth_m is None:
            missing = "intrinsics" if intrinsics is None else "depth on the object"
            note = f"gripper {gripper.name} not converted to pixels (no {missing}): sizes from the training labels"
            return SizePlan(self.label_sizes.sizes_px, "labels", note)
        px_per_m = float(np.sqrt(intrinsics.fx * intrinsics.fy)) / depth_m
        smallest = float(self.label_sizes.sizes_px[:, 0].min())
        return SizePlan(gripper_sizes(gripper, px_per_m, smallest), "gripper")

    def _view(
        self, frame: RGBDFrame, foreground: Foreground, gripper: Gripper | None
    ) -> tuple[ScaleEstimate, CanonicalView, Foreground, SizePlan]:
        """The canonical view around ``foreground``'s primary object, that object there, and the sizes."""
        estimate = estimate_scale(frame, foreground.mask, self.scale_config)
        if estimate.factor == 1.0:
            view = canonical_view(frame, Region.whole(frame.shape), 1.0)
        else:
            # The crop: the object's box grown by the largest label size's reach (a gripper's sizes are known only
            # in the view, so they are bounded by the labels' here and clipped by the region below).
            reach = (max(self.label_sizes.margin_px, 24) + CROP_PAD_PX) / estimate.factor
            box = foreground.region.padded(int(np.ceil(reach)), frame.shape)
            view = canonical_view(frame, box, estimate.factor)
        plan = self.size_plan(view, estimate.object_depth_m, gripper)
        in_view = view.mask_to_view(foreground.mask)
        objects = view.mask_to_view(foreground.objects)
        x, y, width, height = cv2.boundingRect(in_view.view(np.uint8))
        if width == 0:
            raise NoObjectFound(f"no object left in the canonical view (foreground from {foreground.source})")
        corners = np.array([[x, y], [x + width - 1, y + height - 1]])
        region = Region.around(corners, view.frame.shape, margin_px=plan.margin_px)
        viewed = Foreground(mask=in_view, region=region, source=foreground.source, objects=objects)
        return estimate, view, viewed, plan

    def _first_step(
        self, view: CanonicalView, foreground: Foreground, plan: SizePlan, search: SearchConfig
    ) -> tuple[FrameMaps, Candidates, dict[str, float]]:
        timings: dict[str, float] = {}
        mark = time.perf_counter()
        maps = frame_maps(view.frame, foreground.region, foreground.objects)
        timings["features"] = time.perf_counter() - mark
        mark = time.perf_counter()
        automatic = foreground.source not in ("mask", "roi")
        candidates = first_step(maps, self.model.scorer, plan.sizes_px, foreground.mask, search, dilate=automatic)
        timings["step1"] = time.perf_counter() - mark
        if candidates.scores.size == 0:
            raise NoObjectFound(f"no grasp rectangle fits the foreground ({foreground.source}) of this frame")
        return maps, candidates, timings

    def scored_candidates(self, frame: RGBDFrame) -> tuple[Candidates, NDArray[np.float64], Foreground]:
        """Every first-step candidate of the primary object (frame pixels, best first by the first step), the
        forest's probability of each, and the frame's foreground: what a ranking weighs (for choosing the ranking
        in training)."""
        foreground = find_foreground(frame, config=self.foreground_config)
        _, view, viewed, plan = self._view(frame, foreground, None)
        maps, candidates, _ = self._first_step(view, viewed, plan, self.config.search)
        features = extract(view.frame, candidates.params, feature_set_name=self.model.feature_set_name, maps=maps)
        params = candidates.params if view.identity else view.to_frame(candidates.params)
        scored = Candidates(params, candidates.scores, candidates.evaluated)
        return scored, self.model.probability(features), foreground

    def candidates(
        self, frame: RGBDFrame, *, mask: NDArray[np.bool_] | None = None, foreground: Foreground | None = None
    ) -> Candidates:
        """The first step's candidates alone (what the forest would rank) for the primary object, best first, in
        frame pixels; ``foreground``: the frame's automatic foreground under this detector's cues, when the caller
        has found it already (training finds each frame's once), instead of finding it here."""
        if foreground is not None and mask is not None:
            raise ValueError("give a mask or a foreground found already, not both")
        if foreground is None:
            foreground = find_foreground(frame, mask=mask, config=self.foreground_config)
        _, view, viewed, plan = self._view(frame, foreground, None)
        candidates = self._first_step(view, viewed, plan, self.config.search)[1]
        if view.identity:
            return candidates
        return Candidates(view.to_frame(candidates.params), candidates.scores, candidates.evaluated)

    def detect(
        self,
        frame: RGBDFrame,
        *,
        mask: NDArray[np.bool_] | None = None,
        roi: Region | None = None,
        top_k: int = 5,
        search: SearchConfig | None = None,
        gripper: Gripper | None = None,
        max_objects: int | None = None,
        deadline: Deadline = NO_DEADLINE,
        depth_cues: DepthCues | None = None,
        exclude: NDArray[np.float64] | None = None,
        separate_touching: bool = False,
        avoid: NDArray[np.float64] | None = None,
        min_probability: float = 0.0,
    ) -> Detection:
        """The ranked grasps of ``frame``; ``mask`` / ``roi`` restrict the search to where the object is known to
        be; ``gripper`` sets the searched sizes (:mod:`app.core.sizes`); at most ``max_objects`` objects are searched
        (default: the config's); ``depth_cues``: the frame's, from :meth:`depth_cues`, when found already;
        ``exclude`` (n, 5) rectangles (x, y, angle_rad, opening_px, jaw_px; frame pixels) not to answer again (see
        the module docstring); ``separate_touching``: split objects that touch where the depth jumps
        (:mod:`app.core.touching`); ``avoid`` (n, 3) discs (x, y, radius_px; frame pixels) whose candidates are
        answered only when nothing executable lies outside them (see the module docstring); ``min_probability``:
        candidates whose calibrated probability is below it are left out, as excluded ones are (a robot's floor:
        what it answers is the best the robot will execute, not one it refuses). Raises
        :class:`app.errors.NoObjectFound` when there is no foreground, no candidate fits the primary object, or
        every candidate left matches an excluded rectangle or is below ``min_probability``, and
        :class:`app.errors.TimeBudgetExceeded` when ``deadline`` passes before the primary object's grasps are
        ranked; once they are, a spent budget only leaves the secondary objects out."""
        return self.detect_with_candidates(
            frame,
            mask=mask,
            roi=roi,
            top_k=top_k,
            search=search,
            gripper=gripper,
            max_objects=max_objects,
            deadline=deadline,
            depth_cues=depth_cues,
            exclude=exclude,
            separate_touching=separate_touching,
            avoid=avoid,
            min_probability=min_probability,
        )[0]

    def detect_with_candidates(
        self,
        frame: RGBDFrame,
        *,
        mask: NDArray[np.bool_] | None = None,
        roi: Region | None = None,
        top_k: int = 5,
        search: SearchConfig | None = None,
        gripper: Gripper | None = None,
        max_objects: int | None = None,
        deadline: Deadline = NO_DEADLINE,
        depth_cues: DepthCues | None = None,
        exclude: NDArray[np.float64] | None = None,
        separate_touching: bool = False,
        avoid: NDArray[np.float64] | None = None,
        min_probability: float = 0.0,
    ) -> tuple[Detection, Candidates]:
        """:meth:`detect`, and the first step's candidates it ranked for the chosen object (frame pixels; for
        recall@K, without a second search)."""
        if not 0.0 <= min_probability < 1.0:
            raise ValueError(f"min_probability must be in [0, 1), got {min_probability}")
        asked = {
            "mask": mask,
            "roi": roi,
            "top_k": top_k,
            "search": search,
            "gripper": gripper,
            "max_objects": max_objects,
            "deadline": deadline,
            "depth_cues": depth_cues,
            "exclude": exclude,
            "separate_touching": separate_touching,
            "min_probability": min_probability,
        }
        if avoid is None or len(avoid) == 0:
            return self._detect_with_candidates(frame, **asked)
        try:
            detection, candidates = self._detect_with_candidates(
                frame, **asked, avoiding=np.asarray(avoid, dtype=np.float64)
            )
            if not all(found.all_vetoed for found in detection.objects):
                return replace(detection, avoid="applied"), candidates
        except NoObjectFound:
            pass
        detection, candidates = self._detect_with_candidates(frame, **asked)
        return replace(detection, avoid="dropped"), candidates

    def _detect_with_candidates(
        self,
        frame: RGBDFrame,
        *,
        mask: NDArray[np.bool_] | None,
        roi: Region | None,
        top_k: int,
        search: SearchConfig | None,
        gripper: Gripper | None,
        max_objects: int | None,
        deadline: Deadline,
        depth_cues: DepthCues | None,
        exclude: NDArray[np.float64] | None,
        separate_touching: bool,
        min_probability: float = 0.0,
        avoiding: NDArray[np.float64] | None = None,
    ) -> tuple[Detection, Candidates]:
        """:meth:`detect_with_candidates` once, the candidates centred in an ``avoiding`` disc dropped as excluded
        ones are."""
        if top_k < 1:
            raise ValueError(f"top_k must be at least 1, got {top_k}")
        limit = self.config.max_objects if max_objects is None else max_objects
        if limit < 1:
            raise ValueError(f"max_objects must be at least 1, got {limit}")
        start = time.perf_counter()
        foreground = find_foreground(frame, mask=mask, roi=roi, config=self.foreground_config, depth_cues=depth_cues)
        if separate_touching:
            foreground = split_touching(foreground, frame)
        timings = {"foreground": time.perf_counter() - start}
        excluded = None if exclude is None or len(exclude) == 0 else np.asarray(exclude, dtype=np.float64)
        reranker = self.config.answer_ranker if gripper is not None else None
        search_objects = _ObjectSearch(
            self, frame, limit, top_k, search, gripper, timings, deadline, excluded, avoiding, min_probability
        )
        results = search_objects(foreground)
        touching: TouchingSplit = "requested" if separate_touching else "none"
        reason = None if separate_touching or gripper is None else self._split_reason(results, gripper)
        if reason is not None and not deadline.expired:
            touching, split_results = self._split_and_search(frame, foreground, search_objects, timings, reason)
            if split_results is not None:
                results = split_results
        chosen = _chosen(results)
        if reranker is not None:
            results, chosen = _rerank_answers(reranker, results, chosen, top_k)
        best, candidates = results[chosen]
        timings["total"] = time.perf_counter() - start
        detection = Detection(
            grasps=best.grasps,
            candidates=best.candidates,
            evaluated=best.evaluated,
            region=best.region,
            foreground_source=foreground.source,
            used_depth=frame.depth_m is not None,
            timings_ms={k: round(v * 1e3, 3) for k, v in timings.items()},
            scale=best.scale,
            sizes=best.sizes,
            objects=tuple(r[0] for r in results),
            touching_split=touching,
        )
        return detection, candidates

    def _split_reason(self, results: list[tuple[DetectedObject, Candidates]], gripper: Gripper) -> SplitReason | None:
        """Why the objects should be split where they touch and searched again, if they should: ``"fallback"``
        when every candidate of every object was vetoed (``split_when_all_vetoed``); ``"past_reach"`` when the
        answer's best grasp has its object reaching past :data:`app.core.plate_edge.EDGE_REACH_M` on both sides
        across its closing axis (``split_when_past_reach``), as touching neighbours seen as one blob do, so that
        its edge margin and across-offset fraction could not see the object's ends."""
        if self.config.split_when_all_vetoed and all(found.all_vetoed for found, _ in results):
            return "fallback"
        if self.config.split_when_past_reach:
            found = results[_chosen(results)][0]
            margin = None if found.all_vetoed or found.best.check is None else found.best.check.edge_margin_m
            if margin is not None and margin >= EDGE_REACH_M - gripper.plate_width_m / 2 - PAST_REACH_TOLERANCE_M:
                return "past_reach"
        return None

    def _split_and_search(
        self,
        frame: RGBDFrame,
        foreground: Foreground,
        search_objects: _ObjectSearch,
        timings: dict[str, float],
        reason: SplitReason,
    ) -> tuple[TouchingSplit, list[tuple[DetectedObject, Candidates]] | None]:
        """``foreground`` split where its objects touch (:mod:`app.core.touching`) and searched again, for
        ``reason`` (:meth:`_split_reason`). Touching objects seen as one blob are often too wide for the gripper
        together, or hold a finger's volume, though each alone fits, and the checks measure the blob, not the
        object a grasp closes on. Returns ``(reason, results)`` when the split objects have an executable grasp,
        else ``(reason + "_unused", None)`` (nothing split, none executable, or the budget ran out): the unsplit
        answer stands."""
        unused: TouchingSplit = "fallback_unused" if reason == "fallback" else "past_reach_unused"
        mark = time.perf_counter()
        parted = split_touching(foreground, frame)
        timings["split"] = time.perf_counter() - mark
        if parted is foreground:
            return unused, None
        try:
            results = search_objects(parted)
        except (NoObjectFound, TimeBudgetExceeded):
            return unused, None
        if all(found.all_vetoed for found, _ in results):
            return unused, None
        return reason, results

    def _nudged(
        self,
        frame: RGBDFrame,
        maps: FrameMaps,
        candidates: Candidates,
        forest: NDArray[np.float64],
        score: NDArray[np.float64],
        sizes_px: NDArray[np.float64],
    ) -> tuple[Candidates, NDArray[np.float64], NDArray[np.float64]]:
        """The candidates with each of the best ``config.nudge.top`` replaced by its best-scoring nudge where that
        scores higher (:mod:`app.core.nudge`); a nudge keeps its parent's first-step log-odds. ``frame`` and ``maps``
        are the search's (the object's canonical view), ``sizes_px`` the searched (opening, jaw) pairs there."""
        top = np.lexsort((-candidates.scores, -score))[: self.config.nudge.top]
        openings = (float(sizes_px[:, 0].min()), float(sizes_px[:, 0].max()))
        moved, parents = nudges(candidates.params[top], self.config.nudge, openings)
        usable = inside(moved, maps.region)
        moved, parents = moved[usable], top[parents[usable]]
        if moved.shape[0] == 0:
            return candidates, forest, score
        features = extract(frame, moved, feature_set_name=self.model.feature_set_name, maps=maps)
        moved_forest = self.model.probability(features)
        moved_score = ranking_probability(moved_forest, candidates.scores[parents], self.first_step_weight)
        params, forest, score = candidates.params.copy(), forest.copy(), score.copy()
        for parent, index in keep_better(score, moved_score, parents).items():
            params[parent], forest[parent], score[parent] = moved[index], moved_forest[index], moved_score[index]
        return Candidates(params, candidates.scores, candidates.evaluated), forest, score

    def ranking_shape(
        self,
        frame: RGBDFrame,
        foreground: Foreground,
        gripper: Gripper | None = None,
        pieces: NDArray[np.int32] | None = None,
    ) -> tuple[ObjectShape, ObjectShape, GraspChecker]:
        """``(outline, shape, checker)`` of ``foreground``'s primary object: its :class:`ObjectShape`, the same
        centred on its top where depth places it (what the ranking's geometry is measured from), and the
        :class:`GraspChecker` of its grasps (with ``pieces``, see :class:`GraspChecker`)."""
        outline = ObjectShape.of(foreground.mask)
        _ = outline.outline_normals  # (found once, for the ranking's profiles and the checks alike)
        checker = GraspChecker(frame, outline, foreground.objects, gripper, self.config.checks, pieces)
        return outline, outline.centred_at(checker.top_centre_px()), checker

    def _detect_object(
        self,
        frame: RGBDFrame,
        foreground: Foreground,
        label: int,
        top_k: int,
        search: SearchConfig | None,
        gripper: Gripper | None,
        timings: dict[str, float],
        deadline: Deadline,
        exclude: NDArray[np.float64] | None = None,
        avoiding: NDArray[np.float64] | None = None,
        split: Foreground | None = None,
        min_probability: float = 0.0,
    ) -> tuple[DetectedObject, Candidates]:
        """Search object ``label`` of ``foreground`` in its own canonical view; stage times add to ``timings``;
        candidates matching an ``exclude`` rectangle, centred in an ``avoiding`` disc (x, y, radius_px), frame
        pixels, or of a probability below ``min_probability`` are dropped (:class:`_AllExcluded` when none is
        left); ``split``: ``foreground`` cut where touching objects meet, when found already (``piece_centres``)."""
        deadline.check("the first step")
        mark = time.perf_counter()
        target = foreground.for_object(label)
        estimate, view, viewed, plan = self._view(frame, target, gripper)
        timings["view"] = timings.get("view", 0.0) + time.perf_counter() - mark
        maps, candidates, step_timings = self._first_step(view, viewed, plan, search or self.config.search)
        for stage, seconds in step_timings.items():
            timings[stage] = timings.get(stage, 0.0) + seconds
        deadline.check("the second step")
        mark = time.perf_counter()
        features = extract(view.frame, candidates.params, feature_set_name=self.model.feature_set_name, maps=maps)
        forest = self.model.probability(features)
        score = ranking_probability(forest, candidates.scores, self.first_step_weight)
        if self.config.nudge.top:
            candidates, forest, score = self._nudged(view.frame, maps, candidates, forest, score, plan.sizes_px)
        ranker = self.model.geometric_ranker if self.config.geometric_ranking else None
        metric = frame.depth_m is not None and frame.intrinsics is not None
        pieces = None
        if self.config.piece_centres and gripper is not None and metric:
            pieces = object_pieces(target, frame, split)
        if ranker is None:  # (the profiles and the object's top are the second stage's inputs alone)
            shape = ObjectShape.of(target.mask)
            checker = GraspChecker(frame, shape, target.objects, gripper, self.config.checks, pieces)
        else:
            _, shape, checker = self.ranking_shape(frame, target, gripper, pieces)
            frame_params = candidates.params if view.identity else view.to_frame(candidates.params)
            score = ranker.score(score, strip_profiles(shape, frame_params).features)
        probability = score if self.calibration is None else self.calibration(score)
        order = np.lexsort((-candidates.scores, -score))
        shown = candidates.params
        if plan.source == "gripper" and gripper is not None and view.frame.intrinsics is not None:
            # The search rounds sizes to whole pixels (app.core.search), and the pose measures an opening at its
            # rectangle's own depth, not the object's: the rectangles keep within the gripper at theirs.
            assert view.frame.depth_m is not None  # a gripper plan needs depth
            widest, plate = plan.sizes_px.max(axis=0)
            shown = within_gripper(shown, gripper, view.frame.depth_m, view.frame.intrinsics, (widest, plate))
        params = shown if view.identity else view.to_frame(shown)
        if exclude is not None:
            order = order[~CORNELL_METRIC.match_matrix(params[order], exclude).any(axis=1)]
            if order.size == 0:
                raise _AllExcluded(f"every candidate of object {label} matches an excluded rectangle")
        if min_probability > 0:
            order = order[probability[order] >= min_probability]
            if order.size == 0:
                raise _AllExcluded(f"every candidate of object {label} is below min_probability {min_probability}")
        if avoiding is not None:
            offsets = params[order, None, :2] - avoiding[None, :, :2]
            order = order[(np.hypot(offsets[..., 0], offsets[..., 1]) > avoiding[None, :, 2]).all(axis=1)]
            if order.size == 0:
                raise _AllExcluded(f"every candidate of object {label} lies in an avoided disc")
        timings["step2"] = timings.get("step2", 0.0) + time.perf_counter() - mark
        mark = time.perf_counter()
        staged = self.config.execution_ranking and checker.metric and gripper is not None
        stage = self.model.execution_ranker if staged else None
        pool = max(top_k, POOL) if stage is not None else top_k
        kept, checks, skipped, approach, all_vetoed = self._executable(checker, candidates.params, order, params, pool)
        if self.config.square_to_outline and gripper is not None and checker.metric and not all_vetoed:
            checks = squared_checks(checker, kept, checks)
        execution: NDArray[np.float64] | None = None
        if stage is not None and gripper is not None and not all_vetoed:
            kept, execution = _execution_order(stage, gripper, kept, checks, score, top_k)
        kept = kept[:top_k]

        def grasps_of(rows: list[int], lifted: NDArray[np.float64] | None) -> tuple[Grasp, ...]:
            executed = np.array([checks[i].recentred for i in rows])
            if plan.source == "gripper" and gripper is not None and frame.intrinsics is not None:
                assert frame.depth_m is not None
                widest, plate = plan.sizes_px.max(axis=0) / view.factor
                executed = within_gripper(executed, gripper, frame.depth_m, frame.intrinsics, (widest, plate))
            return tuple(
                Grasp(
                    rectangle=GraspRectangle(*params[i]),
                    probability=float(probability[i]),
                    forest_probability=float(forest[i]),
                    first_step_score=float(candidates.scores[i]),
                    ranking_score=float(score[i]),
                    recentred=GraspRectangle(*executed[rank]),
                    check=checks[i],
                    execution_probability=None if lifted is None else float(lifted[rank]),
                )
                for rank, i in enumerate(rows)
            )

        grasps = grasps_of(kept, execution)
        answers: tuple[Grasp, ...] = ()
        reranker = self.config.answer_ranker
        if reranker is not None and stage is not None and gripper is not None and not all_vetoed:
            assert execution is not None  # (the stage ordered them above)
            rows, lifted = self._successive_answers(
                checker,
                candidates.params,
                order,
                params,
                pool,
                stage,
                gripper,
                score,
                checks,
                reranker.answers,
                (kept[0], float(execution[0])),
            )
            answers = grasps_of(rows, lifted)
        timings["checks"] = timings.get("checks", 0.0) + time.perf_counter() - mark
        region = viewed.region
        if not view.identity:
            corners = view.to_frame(np.array([[region.x0, region.y0, 0.0, 1.0, 1.0], [region.x1, region.y1, 0, 1, 1]]))
            region = Region.around(corners[:, :2], frame.shape, margin_px=0)
        found = DetectedObject(
            label=label,
            mask=target.mask,
            region=region,
            grasps=grasps,
            candidates=int(candidates.scores.size),
            evaluated=candidates.evaluated,
            scale=estimate,
            sizes=plan,
            view_factor=view.factor,
            checks_skipped=skipped,
            checks_approach=approach,
            all_vetoed=all_vetoed,
            answers=answers,
        )
        return found, Candidates(params, candidates.scores, candidates.evaluated)

    def _successive_answers(
        self,
        checker: GraspChecker,
        view_params: NDArray[np.float64],
        order: NDArray[np.intp],
        frame_params: NDArray[np.float64],
        pool: int,
        stage: ExecutionRanker,
        gripper: Gripper,
        score: NDArray[np.float64],
        checks: dict[int, GraspCheck],
        answers: int,
        first: tuple[int, float],
    ) -> tuple[list[int], NDArray[np.float64]]:
        """This object's first ``answers`` answers as a robot would get them one after another, each asked with
        the earlier ones as ``exclude`` (:mod:`app.core.answer_ranking`): after ``first`` (the request's own best
        row and its P(lifted)), the candidates matching an earlier answer dropped, the rest thinned, checked
        (``checks``: those made already are reused) and ordered by the execution stage as one request does, its
        best the next answer. Returns their rows and the stage's P(lifted)."""
        rows, lifted = [first[0]], [first[1]]
        left = order
        while len(rows) < answers:
            left = left[~CORNELL_METRIC.match_matrix(frame_params[left], frame_params[rows[-1:]]).any(axis=1)]
            if left.size == 0:
                break
            kept, checks, _, _, all_vetoed = self._executable(checker, view_params, left, frame_params, pool, checks)
            if all_vetoed:
                break
            best, probability = _execution_order(stage, gripper, kept, checks, score, 1)
            rows.append(best[0])
            lifted.append(float(probability[0]))
        return rows, np.array(lifted)

    def _executable(
        self,
        checker: GraspChecker,
        view_params: NDArray[np.float64],
        order: NDArray[np.intp],
        frame_params: NDArray[np.float64],
        top_k: int,
        checks: dict[int, GraspCheck] | None = None,
    ) -> tuple[list[int], dict[int, GraspCheck], dict[str, str], str | None, bool]:
        """The candidates to return, best first: the first ``top_k`` after thinning (``view_params``, in
        ``order``) that no check vetoes, their checks (of the same rectangles in the frame, ``frame_params``; each
        check re-centres its rectangle), what was skipped,
        the checks' approach, and whether every candidate was vetoed (then the best ``top_k`` are returned as they
        are, each saying why). Candidates are checked a batch at a time, as far down the ranking as it takes;
        ``checks``: those already made (added to, and returned)."""
        checks = {} if checks is None else checks
        limit = top_k
        distance, angle = self.config.nms_distance_px, self.config.nms_angle_deg
        while True:
            survivors = thin(view_params, order, distance, angle, limit)
            new = [i for i in survivors if i not in checks]
            if new:
                checks.update(zip(new, checker.check(frame_params[new]).checks, strict=True))
            executable = [i for i in survivors if checks[i].vetoed is None]
            if len(executable) >= top_k or len(survivors) < limit:
                break
            limit *= 2
        if not executable:
            return survivors[:top_k], checks, checker.skipped, checker.approach, True
        return executable[:top_k], checks, checker.skipped, checker.approach, False


def _rerank_answers(
    ranker: AnswerRanker, results: list[tuple[DetectedObject, Candidates]], chosen: int, top_k: int
) -> tuple[list[tuple[DetectedObject, Candidates]], int]:
    """The objects with the re-ranker's best answer first (:mod:`app.core.answer_ranking`). The service's first
    ``ranker.answers`` answers, as a robot asking with ``exclude`` would get them one after another, are each
    object's successive answers (:attr:`DetectedObject.answers`) merged in the service's order (by order score,
    then object, then rank: the order :func:`_chosen` gives), up to the first whose probability is under the
    re-ranker's floor. The object of the best scored becomes the chosen one, its re-ranked answers first (by the
    re-ranker's probability), then its other grasps; ``top_k`` of them. Unchanged when fewer than two answers are
    left."""
    entries = sorted(
        ((k, r) for k, (found, _) in enumerate(results) for r in range(len(found.answers))),
        key=lambda e: (-results[e[0]][0].answers[e[1]].order_score, e[0], e[1]),
    )
    # (a robot's floor refuses an answer under it, and asks no further: those after it were never fitted on)
    reaching = takewhile(lambda e: results[e[0]][0].answers[e[1]].probability >= ranker.min_probability, entries)
    answers = list(reaching)[: ranker.answers]
    if len(answers) < 2:
        return results, chosen
    grasp_of = {e: results[e[0]][0].answers[e[1]] for e in answers}
    rows = [
        answer_features((g.execution_probability, g.probability, g.ranking_score), g.check) for g in grasp_of.values()
    ]
    scored = dict(zip(answers, (float(p) for p in ranker.probability(np.array(rows))), strict=True))
    chosen = max(answers, key=lambda e: (scored[e], -answers.index(e)))[0]
    found, found_candidates = results[chosen]
    ranked = sorted((e for e in answers if e[0] == chosen), key=lambda e: -scored[e])
    first = tuple(replace(grasp_of[e], answer_probability=scored[e]) for e in ranked)
    others = tuple(g for g in found.grasps if all(g.rectangle != f.rectangle for f in first))
    results = list(results)
    results[chosen] = (replace(found, grasps=(first + others)[:top_k]), found_candidates)
    return results, chosen


def _chosen(results: list[tuple[DetectedObject, Candidates]]) -> int:
    """Which object's grasps a detection answers: an object with a grasp the gripper can execute comes before one
    whose every candidate was vetoed, whatever their scores (an all-vetoed object's grasps are ordered by the
    ranking score, not the stage's); then the best order score, then the first."""
    return max(range(len(results)), key=lambda k: (not results[k][0].all_vetoed, results[k][0].best.order_score, -k))


class _AllExcluded(NoObjectFound):
    """Every candidate of one object matches an excluded rectangle: that object is passed over."""


def object_pieces(target: Foreground, frame: RGBDFrame, split: Foreground | None = None) -> NDArray[np.int32] | None:
    """The primary object of ``target`` cut where its depth jumps or folds (:func:`app.core.touching.separate_touching`,
    as touching objects seen as one blob are cut): a label map (H, W) of its pieces, 1 … P, 0 off the object;
    ``None`` when it does not split. ``split``: ``target``'s foreground so cut already (every object of it is cut
    at once, so a search of several objects cuts them once)."""
    split = split_touching(target, frame) if split is None else split
    if split.labels is None or split.labels is target.labels:
        return None
    x, y, width, height = cv2.boundingRect(target.mask.view(np.uint8))
    box = (slice(y, y + height), slice(x, x + width))  # (the object's box: the frame's other pixels are 0)
    inside = np.where(target.mask[box], split.labels[box], 0)
    labels = np.unique(inside[inside > 0])
    if labels.size < 2:
        return None
    pieces = np.zeros(target.mask.shape, np.int32)
    pieces[box] = np.searchsorted(labels, inside) + 1
    pieces[box][inside == 0] = 0
    return pieces


@dataclass
class _ObjectSearch:
    """Searches the objects of a foreground (at most ``limit``, the primary first) with one request's parameters:
    called once per detection, and once more on the split foreground when the fallback of
    :meth:`GraspDetector._split_and_search` acts. Stage times add to ``timings``."""

    detector: GraspDetector
    frame: RGBDFrame
    limit: int
    top_k: int
    search: SearchConfig | None
    gripper: Gripper | None
    timings: dict[str, float]
    deadline: Deadline
    exclude: NDArray[np.float64] | None
    avoiding: NDArray[np.float64] | None = None
    min_probability: float = 0.0

    def __call__(self, foreground: Foreground) -> list[tuple[DetectedObject, Candidates]]:
        """Each object's result, the primary first; raises :class:`NoObjectFound` when the primary object has no
        candidate or every candidate of every object is excluded."""
        frame, config = self.frame, self.detector.config
        metric = frame.depth_m is not None and frame.intrinsics is not None
        # With piece_centres, every object of the foreground is cut at once, for all their searches.
        split = split_touching(foreground, frame) if config.piece_centres and self.gripper and metric else None
        results: list[tuple[DetectedObject, Candidates]] = []
        passed_over = 0  # objects whose every candidate was excluded
        for label in range(1, min(foreground.n_objects, self.limit) + 1):
            if label > 1 and self.deadline.expired:
                break  # the primary object is answered; the budget does not stretch to the others
            try:
                results.append(
                    self.detector._detect_object(
                        self.frame,
                        foreground,
                        label,
                        self.top_k,
                        self.search,
                        self.gripper,
                        self.timings,
                        self.deadline,
                        self.exclude,
                        self.avoiding,
                        split,
                        self.min_probability,
                    )
                )
            except _AllExcluded:
                passed_over += 1
            except NoObjectFound:
                if label == 1:
                    raise  # the primary object must have a grasp; a secondary one without any is left out
        if not results:
            below = f" or is below min_probability {self.min_probability}" if self.min_probability > 0 else ""
            raise NoObjectFound(
                f"every candidate of the {passed_over} object(s) searched matches an excluded rectangle{below}"
            )
        return results


def _execution_order(
    stage: ExecutionRanker,
    gripper: Gripper,
    kept: list[int],
    checks: dict[int, GraspCheck],
    score: NDArray[np.float64],
    top_k: int,
) -> tuple[list[int], NDArray[np.float64]]:
    """The best ``top_k`` of the checked candidates ``kept`` by the execution stage's P(lifted) (ties keep the
    ranking's order), and those probabilities."""
    lifted = stage.probability(execution_features(score[kept], [checks[i] for i in kept], gripper.max_opening_m))
    order = np.argsort(-lifted, kind="stable")[:top_k]
    return [kept[j] for j in order], lifted[order]
