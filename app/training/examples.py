"""Training rectangles per image: the labelled ones, plus negatives mined the way the search will meet them.

Per image (all draws from one seeded ``np.random.Generator``), with the defaults of :class:`ExampleConfig`:

* **labelled** — every ``cpos`` (label 1) and ``cneg`` (label 0) rectangle;
* **random** — ``random_per_image`` = 24 rectangles with a labelled positive's size (×0.8–1.25), any angle, centred
  in the positives' bounding box grown by one opening on each side (where the search looks), kept only when their
  IoU with every positive is below 0.1;
* **rotated** — each positive turned by 45–90° (either way);
* **shifted** — each positive moved along its closing axis by 0.6–1.0 openings (the jaws land on the object);
* **scaled** — each positive scaled ×0.35–0.5 or ×1.8–2.4 (half and half).

An image with more than ``max_positive_rows`` positives (a Jacquard view has 100–170, five plate sizes at each grasp)
contributes that many of them, drawn at random, as labelled rows and as seeds of the perturbed negatives; every
positive still labels the mined rectangles. Every mined rectangle is labelled by the Cornell metric against the image's
positives (1 when it matches one at
30° / IoU 0.25, as a detection would be judged), so a mined rectangle that happens to be a good grasp is not
called a bad one. That gives about 24 + 4 per positive mined rows per image, ~1:3 positives to negatives on
Cornell. ``search_candidates`` (issue #5) adds the search's own candidates, labelled the same way.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.core.foreground import Foreground
from app.core.metrics import CORNELL_METRIC
from app.core.rectangles import iou_matrix, normalise_angle, rectangles_to_array
from app.datasets.sample import GraspSample

KINDS: tuple[str, ...] = ("labelled", "random", "rotated", "shifted", "scaled", "search")
#: A source of extra candidate rectangles (n, 5) for a sample, e.g. the detector's first step; it is handed the
#: sample's automatic foreground when the caller has found it already (``None``: not found yet).
CandidateSource = Callable[[GraspSample, Foreground | None], NDArray[np.float64]]


@dataclass(frozen=True)
class ExampleConfig:
    """How many negatives of each kind to mine (see the module docstring)."""

    random_per_image: int = 24
    random_max_iou: float = 0.1
    rotated_per_positive: int = 1
    shifted_per_positive: int = 1
    scaled_per_positive: int = 1
    max_positive_rows: int = 24
    #: The share of a synthetic engine's image's rows that is kept (:attr:`GraspSample.synthetic`), each row drawn
    #: with this chance after all the mining, from the image's own generator: the rows, and so the features computed
    #: and held, of many synthetic frames at the cost of fewer (issue #33). 1: every row, no draw.
    synthetic_row_share: float = 1.0

    def __post_init__(self) -> None:
        share = self.synthetic_row_share
        if isinstance(share, bool) or not (isinstance(share, int | float) and 0.0 < share <= 1.0):
            raise ValueError(f"synthetic_row_share must be a share of the rows in (0, 1], got {share!r}")


@dataclass(frozen=True, eq=False)
class ImageExamples:
    """Training rectangles of one image: ``params`` (n, 5), ``labels`` (n,) int8 and ``kinds`` (n,) str."""

    params: NDArray[np.float64]
    labels: NDArray[np.int8]
    kinds: NDArray[np.str_]


def _random(
    rng: np.random.Generator, positives: NDArray[np.float64], shape: tuple[int, int], config: ExampleConfig
) -> NDArray[np.float64]:
    if config.random_per_image == 0:
        return np.empty((0, 5))
    margin = positives[:, 3].max()
    low = np.maximum(positives[:, :2].min(axis=0) - margin, 0.0)
    high = np.minimum(positives[:, :2].max(axis=0) + margin, [shape[1] - 1, shape[0] - 1])
    kept: list[NDArray[np.float64]] = []
    for _ in range(4):  # draw in rounds until enough rectangles clear the IoU bound
        n = 3 * config.random_per_image
        sizes = positives[rng.integers(0, len(positives), n), 3:5] * rng.uniform(0.8, 1.25, (n, 1))
        draws = np.column_stack([rng.uniform(low, high, (n, 2)), rng.uniform(-np.pi / 2, np.pi / 2, n), sizes])
        kept += list(draws[iou_matrix(draws, positives).max(axis=1) < config.random_max_iou])
        if len(kept) >= config.random_per_image:
            break
    return np.array(kept[: config.random_per_image]).reshape(-1, 5)


def _perturbed(rng: np.random.Generator, positives: NDArray[np.float64], config: ExampleConfig) -> dict[str, NDArray]:
    rotated = np.repeat(positives, config.rotated_per_positive, axis=0)
    turn = rng.uniform(np.pi / 4, np.pi / 2, len(rotated)) * rng.choice([-1.0, 1.0], len(rotated))
    rotated[:, 2] = normalise_angle(rotated[:, 2] + turn)
    shifted = np.repeat(positives, config.shifted_per_positive, axis=0)
    step = shifted[:, 3] * rng.uniform(0.6, 1.0, len(shifted)) * rng.choice([-1.0, 1.0], len(shifted))
    shifted[:, 0] += step * np.cos(shifted[:, 2])
    shifted[:, 1] += step * np.sin(shifted[:, 2])
    scaled = np.repeat(positives, config.scaled_per_positive, axis=0)
    small = rng.random(len(scaled)) < 0.5
    factor = np.where(small, rng.uniform(0.35, 0.5, len(scaled)), rng.uniform(1.8, 2.4, len(scaled)))
    scaled[:, 3:5] *= factor[:, None]
    return {"rotated": rotated, "shifted": shifted, "scaled": scaled}


def image_examples(
    sample: GraspSample,
    rng: np.random.Generator,
    config: ExampleConfig | None = None,
    candidates: NDArray[np.float64] | None = None,
) -> ImageExamples:
    """The training rectangles of one labelled image (``candidates``: extra rectangles, kind ``search``)."""
    config = ExampleConfig() if config is None else config
    positives = rectangles_to_array(sample.positives)
    negatives = rectangles_to_array(sample.negatives)
    seeds = positives
    if len(positives) > config.max_positive_rows:
        seeds = positives[np.sort(rng.choice(len(positives), config.max_positive_rows, replace=False))]
    params = [seeds, negatives]
    labels = [np.ones(len(seeds), np.int8), np.zeros(len(negatives), np.int8)]
    kinds = [np.full(len(seeds) + len(negatives), "labelled")]
    if len(positives):
        mined = {"random": _random(rng, seeds, sample.frame.shape, config), **_perturbed(rng, seeds, config)}
        if candidates is not None and len(candidates):
            mined["search"] = np.asarray(candidates, dtype=np.float64).reshape(-1, 5)
        for kind, rects in mined.items():
            params.append(rects)
            labels.append(CORNELL_METRIC.match_matrix(rects, positives).any(axis=1).astype(np.int8))
            kinds.append(np.full(len(rects), kind))
    examples = ImageExamples(np.concatenate(params), np.concatenate(labels), np.concatenate(kinds))
    if sample.synthetic and config.synthetic_row_share < 1.0:
        keep = rng.random(len(examples.labels)) < config.synthetic_row_share
        examples = ImageExamples(examples.params[keep], examples.labels[keep], examples.kinds[keep])
    return examples
