"""Two versions of the service over HTTP, request for request: this checkout against another commit's.

Run with ``python -m benchmarks.http_pair --before COMMIT [--runs 64]`` (writes
``reports/bench_runs/http_pair.json`` unless ``--out`` says otherwise). On a machine whose speed drifts by tens of
per cent from one minute to the next (``reports/bench_runs``), two runs of :mod:`benchmarks.detect` minutes apart
cannot tell a change of a millisecond or two; here both services run at once, on the same store's model, and the
requests alternate between them (which one goes first flips every round), so that both meet the same moments of the
machine. The other commit is checked out into a temporary git worktree and served from there. Per frame: each
version's median wall time and server-side stage medians, and the median of the paired differences (this checkout's
minus the other's).
"""

from __future__ import annotations

import subprocess
import tempfile
import time
from contextlib import ExitStack
from pathlib import Path

import httpx
import numpy as np

from benchmarks.serving import samples, serve, upload
from benchmarks.timing import benchmark_parser, machine, write_report

ROOT = Path(__file__).resolve().parents[1]
#: Rounds left out at the start of each frame (both services' first requests on it).
WARMUP = 4


def _commit(ref: str) -> str:
    done = subprocess.run(["git", "rev-parse", ref], cwd=ROOT, capture_output=True, text=True, check=True)
    return done.stdout.strip()


def _median(values: list[float]) -> float:
    return round(float(np.median(values)), 3)


def run(store: Path, before: str, runs: int, out: Path) -> dict:
    frames, source = samples()
    commit = _commit(before)
    with tempfile.TemporaryDirectory() as scratch, ExitStack() as stack:
        tree = Path(scratch) / "before"
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), commit], cwd=ROOT, check=True)
        stack.callback(subprocess.run, ["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, check=False)
        versions = {
            "before": stack.enter_context(serve(store, cwd=tree, timeout_s=300.0)),
            "after": stack.enter_context(serve(store, cwd=ROOT, timeout_s=300.0)),
        }
        clients = {
            name: stack.enter_context(httpx.Client(base_url=served.url, timeout=30.0))
            for name, served in versions.items()
        }
        results = {}
        for sample in frames:
            files, data = upload(sample)
            wall: dict[str, list[float]] = {"before": [], "after": []}
            stages: dict[str, dict[str, list[float]]] = {"before": {}, "after": {}}
            for round_index in range(WARMUP + runs):
                order = ("before", "after") if round_index % 2 else ("after", "before")
                for name in order:
                    start = time.perf_counter()
                    response = clients[name].post("/grasp", files=files, data=data)
                    elapsed_ms = (time.perf_counter() - start) * 1e3
                    response.raise_for_status()
                    if round_index < WARMUP:
                        continue
                    wall[name].append(elapsed_ms)
                    for stage, value in response.json()["timings_ms"].items():
                        stages[name].setdefault(stage, []).append(value)
            results[sample.sample_id] = {
                **{
                    name: {
                        "median_ms": _median(wall[name]),
                        "server_stage_medians_ms": {k: _median(v) for k, v in stages[name].items()},
                    }
                    for name in ("before", "after")
                },
                "paired_difference_median_ms": _median(list(np.subtract(wall["after"], wall["before"]))),
                "pairs": runs,
            }
    cornell = [r for frame, r in results.items() if "/" not in frame]
    report = {
        "frames": source,
        "before": commit,
        "after": _commit("HEAD") + " (and this checkout's uncommitted changes, if any)",
        "machine": machine(),
        "per_frame": results,
        "median_over_frames_ms": {
            name: _median([r[name]["median_ms"] for r in cornell]) for name in ("before", "after")
        },
        "paired_difference_median_over_frames_ms": _median([r["paired_difference_median_ms"] for r in cornell]),
    }
    return write_report(report, out)


def main(argv: list[str] | None = None) -> int:
    parser = benchmark_parser(__doc__, "reports/bench_runs/http_pair.json")
    parser.add_argument("--before", required=True, help="the commit to compare this checkout with")
    parser.add_argument("--runs", type=int, default=64, help="pairs of requests per frame")
    args = parser.parse_args(argv)
    report = run(args.store, args.before, args.runs, args.out)
    for frame, r in report["per_frame"].items():
        print(
            f"{frame}: before {r['before']['median_ms']:.1f} ms, after {r['after']['median_ms']:.1f} ms, "
            f"paired difference {r['paired_difference_median_ms']:+.1f} ms"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
