"""Seeded factories for frames and scenes; every helper takes an explicit ``seed``."""

from __future__ import annotations

import numpy as np

from app.core.forest import WeightedRandomForestClassifier
from app.core.grasp_model import GraspModel
from app.core.linear_scorer import StripLinearScorer
from app.core.rgbd import CameraIntrinsics, RGBDFrame
from app.datasets.synthetic import SyntheticScene, generate_scene

KINECT = CameraIntrinsics.preset("kinect_v1")
#: A quarter-size Kinect (160x120) for tests that write point clouds: same field of view, 16x fewer points.
SMALL_KINECT = CameraIntrinsics(fx=525.0 / 4, fy=525.0 / 4, cx=79.5, cy=59.5)


def make_scene(
    seed: int, *, small: bool = False, n_objects: int | None = None, sample_id: str = "scene"
) -> SyntheticScene:
    """A synthetic scene (640x480 Kinect, or 160x120 with ``small``)."""
    rng = np.random.default_rng(seed)
    if small:
        return generate_scene(
            rng,
            sample_id=sample_id,
            intrinsics=SMALL_KINECT,
            height_px=120,
            width_px=160,
            n_objects=n_objects,
        )
    return generate_scene(rng, sample_id=sample_id, intrinsics=KINECT, n_objects=n_objects)


def make_frame(seed: int, *, height: int = 48, width: int = 64, depth_m: float = 0.7) -> RGBDFrame:
    """A small random frame over a flat plane ``depth_m`` away."""
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, size=(height, width, 3), dtype=np.uint8)
    depth = np.full((height, width), depth_m, dtype=np.float32)
    return RGBDFrame(rgb=rgb, depth_m=depth, intrinsics=KINECT)


def make_grasp_model(seed: int, *, n_trees: int = 4) -> GraspModel:
    """A small, meaningless but valid GraspModel (forest on 43 of the 2110 columns of random rows)."""
    rng = np.random.default_rng(seed)
    columns = np.arange(0, 2110, 50)
    features = rng.random((120, columns.size))
    labels = (features[:, 0] > 0.5).astype(int)
    forest = WeightedRandomForestClassifier(n_trees, random_state=seed).fit(features, labels)
    weights = rng.normal(size=(20, 3, 15)).astype(np.float32)
    return GraspModel(
        feature_set_name="thesis-v1",
        selected_columns=columns,
        forest=forest,
        scorer=StripLinearScorer(weights=weights, bias=0.1),
        positive_sizes_px=rng.uniform(20, 80, size=(10, 2)),
    )
