"""One RGB-D frame in, ranked grasp rectangles out: foreground → maps → first step → forest.

1. **foreground** (:mod:`app.core.foreground`) and the search region: its bounding box grown by the largest
   searched rectangle's half diagonal, so every candidate lies in the maps;
2. **maps** of that region only (:mod:`app.core.features.maps`);
3. **first step** (:mod:`app.core.search`): the linear scorer over every grid rectangle, top ``top_k`` after cell
   non-maximum suppression;
4. **second step**: full feature vectors of those candidates and the weighted forest's probability, blended with
   the first step's own probability σ(log-odds) (``first_step_weight``, below), ranked; the returned grasps are
   thinned so no two are within ``nms_distance_px`` and ``nms_angle_deg`` of each other.

The two models judge a rectangle differently — the forest from all 2110+ features, the first step from its strip
histograms alone — and a little of the second's vote fixes some of the first's ranking errors. Measured (5-fold CV
on the 70 dev images, plus-v1, the same per-fold models ranked both ways; top-1 under the rectangle metric): the
forest alone 92.9 % image-wise / 91.4 % object-wise; blended with weight w, 94.3–97.1 % / 92.9–94.3 % for every w
from 0.02 to 0.3, 90.0 % / 87.1 % at 0.5. The default 0.075 sits in the middle of that plateau (on a log scale),
not at its best point; ``first_step_weight = 0`` ranks by the forest alone, as the thesis does.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from app.core.features.extract import extract
from app.core.features.maps import FrameMaps, Region, frame_maps
from app.core.foreground import Foreground, ForegroundSource, find_foreground
from app.core.grasp_model import GraspModel
from app.core.rectangles import GraspRectangle, angle_difference
from app.core.rgbd import CameraIntrinsics, RGBDFrame
from app.core.search import Candidates, SearchConfig, first_step, search_sizes
from app.errors import NoObjectFound


@dataclass(frozen=True)
class DetectorConfig:
    """Detection parameters: the first step's, how much its probability weighs in the ranking (the module
    docstring), and how the returned grasps are thinned."""

    search: SearchConfig = field(default_factory=SearchConfig)
    nms_distance_px: float = 10.0
    nms_angle_deg: float = 20.0
    first_step_weight: float = 0.075

    def __post_init__(self) -> None:
        if not 0.0 <= self.first_step_weight <= 1.0:
            raise ValueError(f"first_step_weight must be in [0, 1], got {self.first_step_weight}")


@dataclass(frozen=True)
class Grasp:
    """A ranked grasp: the rectangle, the probability that it holds that ranks it (the forest's blended with the
    first step's, see the module docstring), the forest's own, and the first step's log-odds."""

    rectangle: GraspRectangle
    probability: float
    forest_probability: float
    first_step_score: float

    def __post_init__(self) -> None:
        for name in ("probability", "forest_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")


@dataclass(frozen=True)
class Detection:
    """A detection: grasps best first (at least one), and how they were found.

    Attributes:
        grasps: ranked grasps after thinning, best first.
        candidates: the first step's survivors that the forest scored.
        evaluated: rectangles the first step scored.
        region: the searched region (image pixels).
        foreground_source: where the object mask came from.
        used_depth: whether depth fed the features (False for an RGB-only frame).
        timings_ms: per-stage wall time: foreground, features (maps), step1, step2, total.
    """

    grasps: tuple[Grasp, ...]
    candidates: int
    evaluated: int
    region: Region
    foreground_source: ForegroundSource
    used_depth: bool
    timings_ms: dict[str, float]

    def __post_init__(self) -> None:
        if not self.grasps:
            raise ValueError("a detection holds at least one grasp")
        probabilities = [g.probability for g in self.grasps]
        if probabilities != sorted(probabilities, reverse=True):
            raise ValueError("grasps must be ordered best first")

    @property
    def best(self) -> Grasp:
        """The highest-probability grasp."""
        return self.grasps[0]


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


class GraspDetector:
    """Runs a :class:`GraspModel` on frames (stateless between calls; safe to share)."""

    def __init__(self, model: GraspModel, config: DetectorConfig | None = None) -> None:
        self.model = model
        self.config = config or DetectorConfig()
        self.sizes_px = search_sizes(model.positive_sizes_px)
        half_diagonal = float(np.hypot(*self.sizes_px.max(axis=0))) / 2
        self.margin_px = math.ceil(half_diagonal) + 4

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

    def _first_step(
        self, frame: RGBDFrame, mask: NDArray[np.bool_] | None, roi: Region | None, search: SearchConfig
    ) -> tuple[Foreground, FrameMaps, Candidates, dict[str, float]]:
        timings: dict[str, float] = {}
        mark = time.perf_counter()
        foreground = find_foreground(frame, mask=mask, roi=roi, margin_px=self.margin_px)
        timings["foreground"] = time.perf_counter() - mark
        mark = time.perf_counter()
        maps = frame_maps(frame, foreground.region, foreground.objects)
        timings["features"] = time.perf_counter() - mark
        mark = time.perf_counter()
        automatic = foreground.source not in ("mask", "roi")
        candidates = first_step(maps, self.model.scorer, self.sizes_px, foreground.mask, search, dilate=automatic)
        timings["step1"] = time.perf_counter() - mark
        if candidates.scores.size == 0:
            raise NoObjectFound(f"no grasp rectangle fits the foreground ({foreground.source}) of this frame")
        return foreground, maps, candidates, timings

    def candidates(self, frame: RGBDFrame, *, mask: NDArray[np.bool_] | None = None) -> Candidates:
        """The first step's candidates alone (what the forest would rank), best first."""
        return self._first_step(frame, mask, None, self.config.search)[2]

    def detect(
        self,
        frame: RGBDFrame,
        *,
        mask: NDArray[np.bool_] | None = None,
        roi: Region | None = None,
        top_k: int = 5,
        search: SearchConfig | None = None,
    ) -> Detection:
        """The ranked grasps of ``frame``; ``mask`` / ``roi`` restrict the search to where the object is known to
        be. Raises :class:`app.errors.NoObjectFound` when there is no foreground or no candidate fits it."""
        return self.detect_with_candidates(frame, mask=mask, roi=roi, top_k=top_k, search=search)[0]

    def detect_with_candidates(
        self,
        frame: RGBDFrame,
        *,
        mask: NDArray[np.bool_] | None = None,
        roi: Region | None = None,
        top_k: int = 5,
        search: SearchConfig | None = None,
    ) -> tuple[Detection, Candidates]:
        """:meth:`detect`, and the first step's candidates it ranked (for recall@K, without a second search)."""
        if top_k < 1:
            raise ValueError(f"top_k must be at least 1, got {top_k}")
        start = time.perf_counter()
        foreground, maps, candidates, timings = self._first_step(frame, mask, roi, search or self.config.search)
        mark = time.perf_counter()
        features = extract(frame, candidates.params, feature_set_name=self.model.feature_set_name, maps=maps)
        forest = self.model.probability(features)
        probability = ranking_probability(forest, candidates.scores, self.config.first_step_weight)
        order = np.lexsort((-candidates.scores, -probability))
        kept = thin(candidates.params, order, self.config.nms_distance_px, self.config.nms_angle_deg, top_k)
        timings["step2"] = time.perf_counter() - mark
        timings["total"] = time.perf_counter() - start
        grasps = tuple(
            Grasp(
                rectangle=GraspRectangle(*candidates.params[i]),
                probability=float(probability[i]),
                forest_probability=float(forest[i]),
                first_step_score=float(candidates.scores[i]),
            )
            for i in kept
        )
        detection = Detection(
            grasps=grasps,
            candidates=int(candidates.scores.size),
            evaluated=candidates.evaluated,
            region=foreground.region,
            foreground_source=foreground.source,
            used_depth=frame.depth_m is not None,
            timings_ms={k: round(v * 1e3, 3) for k, v in timings.items()},
        )
        return detection, candidates
