"""Counts over a dataset: what ``python -m app.datasets summary`` prints."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass

import numpy as np

from app.datasets.sample import GraspSample


@dataclass(frozen=True)
class DatasetSummary:
    """Counts over a dataset. Depths are camera z in metres over valid pixels; NaN when no sample has depth."""

    images: int
    objects: int
    positives: int
    negatives: int
    skipped_positives: int
    skipped_negatives: int
    depth_min_m: float
    depth_max_m: float
    missing_depth_fraction: float

    @property
    def positives_in_files(self) -> int:
        """Positive rectangles listed in the files, the skipped ones included."""
        return self.positives + self.skipped_positives

    @property
    def negatives_in_files(self) -> int:
        """Negative rectangles listed in the files, the skipped ones included."""
        return self.negatives + self.skipped_negatives

    def as_dict(self) -> dict[str, float | int]:
        """Plain-JSON view, derived counts included."""
        out: dict[str, float | int] = asdict(self)
        out["positives_in_files"] = self.positives_in_files
        out["negatives_in_files"] = self.negatives_in_files
        return out

    def as_text(self) -> str:
        """Human-readable lines."""
        return "\n".join(
            [
                f"images:                 {self.images}",
                f"objects:                {self.objects}",
                f"positive rectangles:    {self.positives_in_files} in files, {self.positives} valid, "
                f"{self.skipped_positives} skipped (NaN/degenerate)",
                f"negative rectangles:    {self.negatives_in_files} in files, {self.negatives} valid, "
                f"{self.skipped_negatives} skipped (NaN/degenerate)",
                f"depth (camera z):       {self.depth_min_m:.3f} .. {self.depth_max_m:.3f} m, "
                f"{100 * self.missing_depth_fraction:.2f} % missing",
            ]
        )


def summarise(samples: Iterable[GraspSample]) -> DatasetSummary:
    """Walk the samples once (lazily) and count."""
    images = positives = negatives = skipped_pos = skipped_neg = 0
    missing = pixels = 0
    depth_min, depth_max = math.inf, -math.inf
    objects: set[str] = set()
    for sample in samples:
        images += 1
        positives += len(sample.positives)
        negatives += len(sample.negatives)
        skipped_pos += sample.skipped_positives
        skipped_neg += sample.skipped_negatives
        if sample.object_id is not None:
            objects.add(sample.object_id)
        depth = sample.frame.depth_m
        if depth is not None and sample.frame.valid_depth is not None:
            valid = depth[sample.frame.valid_depth]
            depth_min, depth_max = min(depth_min, float(valid.min())), max(depth_max, float(valid.max()))
            missing += int(depth.size - valid.size)
            pixels += depth.size
    return DatasetSummary(
        images=images,
        objects=len(objects),
        positives=positives,
        negatives=negatives,
        skipped_positives=skipped_pos,
        skipped_negatives=skipped_neg,
        depth_min_m=depth_min if pixels else float(np.nan),
        depth_max_m=depth_max if pixels else float(np.nan),
        missing_depth_fraction=missing / pixels if pixels else float(np.nan),
    )
