"""Label-preserving augmentation: a frame and its rectangles mirrored together.

A left-right mirror keeps every grasp a grasp: pixel x ↦ W − 1 − x, angle ↦ −angle, sizes unchanged, and the camera
mirrors with the image (cx ↦ W − 1 − cx), so back-projection stays consistent. Depth is mirrored as it is (camera z
does not change). Rotations by quarter turns would also preserve labels but move the principal point off a real
camera's; they are left out.
"""

from __future__ import annotations

import numpy as np

from app.core.rectangles import GraspRectangle, normalise_angle
from app.core.rgbd import CameraIntrinsics, RGBDFrame
from app.datasets.sample import GraspSample


def _mirror_rectangle(rect: GraspRectangle, width: int) -> GraspRectangle:
    return GraspRectangle(
        x=width - 1 - rect.x,
        y=rect.y,
        angle=float(normalise_angle(-rect.angle)),
        opening_px=rect.opening_px,
        jaw_px=rect.jaw_px,
    )


def mirror_sample(sample: GraspSample) -> GraspSample:
    """The sample mirrored left-right (same ``sample_id``, so grouped folds keep both copies together)."""
    frame = sample.frame
    width = frame.shape[1]
    intrinsics = frame.intrinsics
    if intrinsics is not None:
        intrinsics = CameraIntrinsics(
            fx=intrinsics.fx, fy=intrinsics.fy, cx=width - 1 - intrinsics.cx, cy=intrinsics.cy
        )
    mirrored = RGBDFrame(
        rgb=np.ascontiguousarray(frame.rgb[:, ::-1]),
        depth_m=None if frame.depth_m is None else np.ascontiguousarray(frame.depth_m[:, ::-1]),
        intrinsics=intrinsics,
        background_rgb=None if frame.background_rgb is None else np.ascontiguousarray(frame.background_rgb[:, ::-1]),
    )
    return GraspSample(
        sample_id=sample.sample_id,
        frame=mirrored,
        positives=tuple(_mirror_rectangle(r, width) for r in sample.positives),
        negatives=tuple(_mirror_rectangle(r, width) for r in sample.negatives),
        object_id=sample.object_id,
        mask=None if sample.mask is None else np.ascontiguousarray(sample.mask[:, ::-1]),
        dataset=sample.dataset,
        trial_labels=sample.trial_labels,
        synthetic=sample.synthetic,
    )
