"""One labelled frame of a grasp dataset."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.core.rectangles import GraspRectangle
from app.core.rgbd import RGBDFrame


@dataclass(frozen=True, eq=False)
class GraspSample:
    """A frame with its labelled grasp rectangles (image pixels, see ``app.core.rectangles``).

    Attributes:
        sample_id: the dataset's name for the frame, e.g. ``"pcd0100"``.
        frame: the RGB-D frame (depth as camera z, metres).
        positives: rectangles labelled graspable.
        negatives: rectangles labelled not graspable (empty when the dataset has none, e.g. Jacquard).
        object_id: which physical object the frame shows, when known (for object-wise folds).
        mask: object mask (H, W) bool, True on the object, when the dataset ships one (Jacquard).
        skipped_positives / skipped_negatives: labels dropped while reading (non-finite or degenerate vertices).
        dataset: which kind of dataset it comes from (``"cornell"``, ``"jacquard"``, ``"synthetic"``, or the name a
            Cornell-layout folder gives itself, e.g. ``"baxter-sim"``), ``""`` when unknown; evaluation reports per
            dataset and keeps every dataset in every fold.
        trial_labels: the rectangles are a robot's trials labelled by their outcomes (the simulated Baxter's,
            ``clients/baxter_sim/collect.py``), not a labeller's: only what was tried is labelled (an untried good
            grasp is no negative) and their sizes are what the service drew for a gripper. The forest learns from
            them; the search's sizes and the ranking study (blend weight, calibration) use the labellers' images.
        synthetic: the frame and its labels were made by a synthetic data engine (``synth/``): rendered, labelled from
            geometry. Its labels are partial as a robot's trials are (only the sampled contacts are labelled), and
            it is training data only: a synthetic frame never counts in a real figure (evaluation leaves it out of
            every test set).
    """

    sample_id: str
    frame: RGBDFrame
    positives: tuple[GraspRectangle, ...]
    negatives: tuple[GraspRectangle, ...] = ()
    object_id: str | None = None
    mask: NDArray[np.bool_] | None = None
    skipped_positives: int = 0
    skipped_negatives: int = 0
    dataset: str = ""
    trial_labels: bool = False
    synthetic: bool = False

    @property
    def partial_labels(self) -> bool:
        """Whether only some rectangles are labelled (a robot's trials, a synthetic engine's samples): the forest
        learns from them, but not the search's sizes nor the ranking's blend weight and calibration."""
        return self.trial_labels or self.synthetic

    def __post_init__(self) -> None:
        if not self.sample_id:
            raise ValueError("sample_id must not be empty")
        for name in ("positives", "negatives"):
            rects = getattr(self, name)
            if not all(isinstance(r, GraspRectangle) for r in rects):
                raise TypeError(f"{name} must hold GraspRectangle instances")
            object.__setattr__(self, name, tuple(rects))
        if self.mask is not None and self.mask.shape != self.frame.shape:
            raise ValueError(f"mask shape {self.mask.shape} != frame shape {self.frame.shape}")
