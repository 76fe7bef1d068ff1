"""Detection benchmark: in-process and over HTTP (writes reports/bench_detect.json).

Run with ``make bench`` or ``python -m benchmarks.detect [--store model_store] [--runs 30]``. Uses the store's
active model and Cornell frames when ``../shared/data`` is present (a synthetic frame otherwise), and two 1024 × 1024
Jacquard views when ``jacquard-more`` is there. HTTP: uvicorn serves the app on loopback in a child process; each
request uploads the RGB PNG and the depth TIFF as multipart — for Cornell the range with ``intrinsics=kinect_v1``
and ``depth_kind=range``, as a Cornell user would; for Jacquard camera z with ``depth_kind=z`` and no intrinsics
(Jacquard publishes none).
"""

from __future__ import annotations

from pathlib import Path

import httpx
import numpy as np

from app.core.detector import GraspDetector
from app.datasets.sample import GraspSample
from app.store import ModelStore
from benchmarks.serving import samples, serve, upload
from benchmarks.timing import benchmark_parser, machine, time_ms, top_functions, write_report


def _http(store: Path, frames: list[GraspSample], runs: int) -> dict:
    with serve(store) as served, httpx.Client(base_url=served.url, timeout=30.0) as client:
        results = {}
        for sample in frames:
            files, data = upload(sample)
            server_ms = []

            def post(files: dict = files, data: dict = data, server_ms: list = server_ms) -> None:
                response = client.post("/grasp", files=files, data=data)
                response.raise_for_status()
                server_ms.append(response.json()["timings_ms"]["total"])

            timing = time_ms(post, repeats=runs)
            timing["server_total_median_ms"] = round(float(np.median(server_ms)), 3)
            results[sample.sample_id] = timing
        return results


def run(store: Path, runs: int, out: Path) -> dict:
    stored = ModelStore(store).load("grasp-forest")
    detector = GraspDetector(stored.model)
    frames, source = samples()
    in_process = {}
    for sample in frames:
        stages: dict[str, list[float]] = {}

        def detect(sample: GraspSample = sample, stages: dict = stages) -> None:
            for stage, value in detector.detect(sample.frame).timings_ms.items():
                stages.setdefault(stage, []).append(value)

        timing = time_ms(detect, repeats=runs)
        timing["stage_medians_ms"] = {k: round(float(np.median(v)), 3) for k, v in stages.items()}
        in_process[sample.sample_id] = timing
    report = {
        "frames": source,
        "model": f"{stored.name} {stored.version} ({stored.model.feature_set_name})",
        "machine": machine(),
        "in_process": in_process,
        "in_process_p50_ms_median_over_frames": round(
            float(np.median([t["median_ms"] for k, t in in_process.items() if "/" not in k])), 3
        ),
        "profile": top_functions(lambda: detector.detect(frames[0].frame), repeats=10, limit=12),
    }
    http = _http(store, frames, runs)
    report["http"] = http
    report["http_p50_ms_median_over_frames"] = round(
        float(np.median([t["median_ms"] for k, t in http.items() if "/" not in k])), 3
    )
    return write_report(report, out)


def main(argv: list[str] | None = None) -> int:
    parser = benchmark_parser(__doc__, "reports/bench_detect.json")
    parser.add_argument("--runs", type=int, default=30)
    args = parser.parse_args(argv)
    report = run(args.store, args.runs, args.out)
    for frame, t in report["in_process"].items():
        print(f"in-process {frame}: p50 {t['median_ms']:.1f} ms  stages {t['stage_medians_ms']}")
    for frame, t in report["http"].items():
        print(f"http       {frame}: p50 {t['median_ms']:.1f} ms (server {t['server_total_median_ms']:.1f} ms)")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
