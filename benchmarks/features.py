"""Feature benchmark: per-pixel maps, per-angle search work and full vectors (writes reports/bench_features.json).

Run with ``make bench`` or ``python -m benchmarks.features [--out PATH]``. Uses Cornell pcd0100 when
``../shared/data`` is present, a synthetic 640×480 scene otherwise; the report says which.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from app.core.features.extract import extract, rectangle_params
from app.core.features.image_filters import filter_maps
from app.core.features.maps import Region, frame_maps
from app.core.features.search_maps import rotated_integrals, score_components
from app.core.features.surface import surface_maps
from app.core.rgbd import CameraIntrinsics
from app.core.search import SearchConfig
from app.datasets.cornell import CornellDataset
from app.datasets.sample import GraspSample
from app.datasets.synthetic import generate_scene
from benchmarks.timing import SHARED_DATA, machine, time_ms, top_functions

SEARCH_ANGLES_DEG = np.arange(0.0, 180.0, SearchConfig().angle_step_deg)  # what the search sweeps
OBJECT_REGION_PX = 200
N_CANDIDATES = 100


def _frame_sample() -> tuple[GraspSample, str]:
    cornell = SHARED_DATA / "cornell"
    if cornell.is_dir():
        return CornellDataset(cornell).load("pcd0100"), "cornell pcd0100"
    rng = np.random.default_rng(0)
    return generate_scene(rng, intrinsics=CameraIntrinsics.preset("kinect_v1"), n_objects=1).sample, "synthetic 640x480"


def _object_region(sample: GraspSample) -> Region:
    """A 200×200 px region centred on the labelled grasps: the size of a foreground box around one object."""
    centre = np.mean([[r.x, r.y] for r in sample.positives], axis=0)
    h, w = sample.frame.shape
    half = OBJECT_REGION_PX // 2
    x0 = int(np.clip(centre[0] - half, 0, w - OBJECT_REGION_PX))
    y0 = int(np.clip(centre[1] - half, 0, h - OBJECT_REGION_PX))
    return Region(x0, y0, x0 + OBJECT_REGION_PX, y0 + OBJECT_REGION_PX)


def _candidates(sample: GraspSample, region: Region, rng: np.random.Generator) -> np.ndarray:
    """100 rectangles of the labelled sizes at random centres and angles inside the region."""
    sizes = rectangle_params(list(sample.positives))[:, 3:5]
    picks = sizes[rng.integers(0, len(sizes), N_CANDIDATES)]
    centres = rng.uniform([region.x0 + 30, region.y0 + 30], [region.x1 - 30, region.y1 - 30], size=(N_CANDIDATES, 2))
    angles = rng.uniform(-np.pi / 2, np.pi / 2, N_CANDIDATES)
    return np.column_stack([centres, angles, picks])


def run(out: Path) -> dict:
    sample, source = _frame_sample()
    frame = sample.frame
    region = _object_region(sample)
    rng = np.random.default_rng(0)
    candidates = _candidates(sample, region, rng)
    weights = rng.normal(size=(20, 3, 15)).astype(np.float32)
    cloud = frame.point_cloud()
    maps = frame_maps(frame, region)
    components = score_components(maps, weights)
    step = SearchConfig().map_step_px
    search_components = score_components(maps, weights, step)

    def per_angle_all() -> None:
        for angle in SEARCH_ANGLES_DEG:
            rotated_integrals(search_components, float(np.radians(angle)))

    timings = {
        "filter_maps_full_frame": time_ms(lambda: filter_maps(frame.rgb)),
        "surface_maps_full_frame": time_ms(lambda: surface_maps(cloud), repeats=20),
        "frame_maps_full_frame": time_ms(lambda: frame_maps(frame), repeats=20),
        "frame_maps_object_region": time_ms(lambda: frame_maps(frame, region)),
        "score_components_object_region": time_ms(lambda: score_components(maps, weights)),
        "per_angle_rotate_and_integrals": time_ms(lambda: rotated_integrals(components, np.radians(40.0)), repeats=100),
        # What the search runs: components averaged over step × step blocks, then each angle on that grid.
        "search_score_components_object_region": time_ms(lambda: score_components(maps, weights, step)),
        "search_per_angle_rotate_and_integrals": time_ms(
            lambda: rotated_integrals(search_components, np.radians(40.0)), repeats=100
        ),
        "search_all_angles_rotate_and_integrals": time_ms(per_angle_all),
        "extract_100_with_maps_given": time_ms(lambda: extract(frame, candidates, maps=maps)),
        "extract_100_including_maps": time_ms(lambda: extract(frame, candidates)),
        "extract_100_fpfh_with_maps_given": time_ms(
            lambda: extract(frame, candidates, maps=maps, feature_set_name="thesis-fpfh-v1"), repeats=5, warmup=1
        ),
    }
    report = {
        "frame": source,
        "frame_shape": list(frame.shape),
        "object_region": {"x0": region.x0, "y0": region.y0, "shape": list(region.shape)},
        "search_angles_deg": SEARCH_ANGLES_DEG.tolist(),
        "search_map_step_px": step,
        "candidates": N_CANDIDATES,
        "machine": machine(),
        "timings": timings,
        "profiles": {
            "frame_maps_object_region": top_functions(lambda: frame_maps(frame, region)),
            "extract_100_with_maps_given": top_functions(lambda: extract(frame, candidates, maps=maps)),
        },
        "edge_filters_under_rotation": "channel permutation (exact at multiples of 30°, nearest multiple otherwise)",
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n")
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("reports/bench_features.json"))
    args = parser.parse_args(argv)
    report = run(args.out)
    for name, t in report["timings"].items():
        print(f"{name:40s} {t['median_ms']:9.2f} ms (p90 {t['p90_ms']:.2f})")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
