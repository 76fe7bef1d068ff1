"""Detection in-process with the first step's per-opening quota and without it, detection for detection.

Run with ``python -m benchmarks.search_pair [--runs 40]`` (writes ``reports/bench_runs/search_pair.json`` unless
``--out`` says otherwise). The store's active model runs on the benchmark frames (:func:`benchmarks.serving.samples`)
with ``SearchConfig.per_opening`` on (detection's default) and off (the plain top candidates), alternating which goes
first every round, so that both meet the same moments of a machine whose speed drifts. Per frame: each setting's
median wall time and stage medians, and the median of the paired differences (quota minus plain).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from app.core.detector import DetectorConfig, GraspDetector
from app.core.search import SearchConfig
from app.store import ModelStore
from benchmarks.serving import samples
from benchmarks.timing import benchmark_parser, machine, write_report

#: Rounds left out at the start of each frame.
WARMUP = 3


def _stage_medians(stages: list[dict[str, float]]) -> dict[str, float]:
    return {key: round(float(np.median([s[key] for s in stages])), 3) for key in stages[0]}


def run(store: Path, runs: int, out: Path) -> dict:
    stored = ModelStore(store).load("grasp-forest")
    detectors = {
        "quota": GraspDetector(stored.model, DetectorConfig(search=SearchConfig(per_opening=True))),
        "plain": GraspDetector(stored.model, DetectorConfig(search=SearchConfig(per_opening=False))),
    }
    for detector in detectors.values():
        detector.warm_up()
    frames, source = samples()
    results = {}
    for sample in frames:
        wall: dict[str, list[float]] = {name: [] for name in detectors}
        stages: dict[str, list[dict[str, float]]] = {name: [] for name in detectors}
        for round_index in range(WARMUP + runs):
            order = list(detectors) if round_index % 2 == 0 else list(reversed(detectors))
            for name in order:
                start = time.perf_counter()
                detection = detectors[name].detect(sample.frame)
                elapsed = (time.perf_counter() - start) * 1e3
                if round_index >= WARMUP:
                    wall[name].append(elapsed)
                    stages[name].append(detection.timings_ms)
        differences = np.array(wall["quota"]) - np.array(wall["plain"])
        results[sample.sample_id] = {
            **{f"{name}_median_ms": round(float(np.median(wall[name])), 3) for name in detectors},
            "paired_difference_median_ms": round(float(np.median(differences)), 3),
            **{f"{name}_stage_medians_ms": _stage_medians(stages[name]) for name in detectors},
        }
    report = {
        "frames": source,
        "model": f"{stored.name} {stored.version} ({stored.model.feature_set_name})",
        "runs": runs,
        "machine": machine(),
        "frames_results": results,
    }
    return write_report(report, out)


def main(argv: list[str] | None = None) -> int:
    parser = benchmark_parser(__doc__, "reports/bench_runs/search_pair.json")
    parser.add_argument("--runs", type=int, default=40, help="pairs of detections per frame")
    args = parser.parse_args(argv)
    report = run(args.store, args.runs, args.out)
    for frame, r in report["frames_results"].items():
        print(
            f"{frame}: quota {r['quota_median_ms']:.1f} ms, plain {r['plain_median_ms']:.1f} ms, "
            f"paired difference {r['paired_difference_median_ms']:+.2f} ms"
        )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
