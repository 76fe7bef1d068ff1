"""What the execution stage costs: one model, in-process, with the stage on and off, request for request.

Run with ``python -m benchmarks.execution_pair [--store model_store] [--runs 40]`` (writes
``reports/bench_runs/execution_pair.json`` unless ``--out`` says otherwise). The store's active model must have an
execution stage (:mod:`app.core.execution_ranking`). Per Cornell frame (with intrinsics, as a user sending
``intrinsics=kinect_v1`` would) and the ``rethink_electric`` gripper, at the service's default ``top_k`` of 5, the two
detectors alternate (which goes first flips every round), so both meet the same moments of a machine whose speed
drifts; the report gives each one's median and the median of the paired differences (on minus off).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from app.core.detector import DetectorConfig, GraspDetector
from app.core.gripper import Gripper
from app.store import ModelStore
from benchmarks.serving import samples
from benchmarks.timing import benchmark_parser, machine, write_report

#: The service's default number of grasps answered.
TOP_K = 5
#: Rounds left out at the start of each frame.
WARMUP = 3


def _median(values: list[float]) -> float:
    return round(float(np.median(values)), 3)


def run(store_path: Path, runs: int, out: Path) -> dict:
    stored = ModelStore(store_path).load("grasp-forest")
    if stored.model.execution_ranker is None:
        raise SystemExit(f"{stored.name} {stored.version} has no execution stage: nothing to measure")
    detectors = {
        "stage_on": GraspDetector(stored.model),
        "stage_off": GraspDetector(stored.model, DetectorConfig(execution_ranking=False)),
    }
    gripper = Gripper.preset("rethink_electric")
    frames, source = samples()
    results = {}
    for sample in frames:
        if sample.frame.intrinsics is None:
            continue  # no metres: the stage does not act
        times: dict[str, list[float]] = {name: [] for name in detectors}
        same_best = 0
        for round_ in range(WARMUP + runs):
            order = list(detectors) if round_ % 2 == 0 else list(reversed(detectors))
            best = {}
            for name in order:
                start = time.perf_counter()
                detection = detectors[name].detect(sample.frame, top_k=TOP_K, gripper=gripper)
                elapsed = (time.perf_counter() - start) * 1000.0
                best[name] = detection.best.rectangle
                if round_ >= WARMUP:
                    times[name].append(elapsed)
            same_best += round_ >= WARMUP and best["stage_on"] == best["stage_off"]
        differences = [a - b for a, b in zip(times["stage_on"], times["stage_off"], strict=True)]
        results[sample.sample_id] = {
            "stage_on_median_ms": _median(times["stage_on"]),
            "stage_off_median_ms": _median(times["stage_off"]),
            "paired_difference_median_ms": _median(differences),
            "same_best_grasp": same_best == runs,
        }
    report = {
        "frames": source,
        "model": f"{stored.name} {stored.version}",
        "gripper": "rethink_electric",
        "top_k": TOP_K,
        "runs": runs,
        "machine": machine(),
        "per_frame": results,
    }
    return write_report(report, out)


def main(argv: list[str] | None = None) -> int:
    parser = benchmark_parser(__doc__, "reports/bench_runs/execution_pair.json")
    parser.add_argument("--runs", type=int, default=40)
    args = parser.parse_args(argv)
    report = run(args.store, args.runs, args.out)
    for frame, r in report["per_frame"].items():
        print(
            f"{frame}: on {r['stage_on_median_ms']:.1f} ms, off {r['stage_off_median_ms']:.1f} ms, paired "
            f"{r['paired_difference_median_ms']:+.2f} ms (same best: {r['same_best_grasp']})"
        )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
