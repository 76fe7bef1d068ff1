"""Load check (``make loadtest``): a bounded loopback load at rising concurrency against uvicorn with two workers
(or any running stack, ``--url``, e.g. the compose file's load balancer); writes reports/load.json.

Each step runs ``--step-s`` seconds (60 by default) with N clients, each posting Cornell frames (range TIFF,
``intrinsics=kinect_v1``; a synthetic frame without ../shared/data) back to back. Per step: throughput, latency
percentiles as the client sees them, and errors (any answer but 200, and transport failures; the target is
none). The headline is the highest throughput whose p99 is at most 250 ms. The clients run on the same machine
as the server, so they take some of its cores: ``machine`` in the report says how many there are.
"""

from __future__ import annotations

import threading
import time
from contextlib import nullcontext
from pathlib import Path

import httpx
import numpy as np

from benchmarks.serving import Served, samples, serve, upload
from benchmarks.timing import benchmark_parser, machine, write_report

P99_TARGET_MS = 250.0


def _step(url: str, uploads: list[tuple[dict, dict]], clients: int, seconds: float) -> dict:
    latencies: list[float] = []
    errors: dict[str, int] = {}
    lock = threading.Lock()
    stop_at = time.monotonic() + seconds

    def client(k: int) -> None:
        with httpx.Client(base_url=url, timeout=30.0) as http:
            n = k
            while time.monotonic() < stop_at:
                files, data = uploads[n % len(uploads)]
                n += 1
                start = time.perf_counter()
                try:
                    status = str(http.post("/grasp", files=files, data=data).status_code)
                except httpx.TransportError as error:
                    status = type(error).__name__
                elapsed_ms = (time.perf_counter() - start) * 1e3
                with lock:
                    if status == "200":
                        latencies.append(elapsed_ms)
                    else:
                        errors[status] = errors.get(status, 0) + 1

    threads = [threading.Thread(target=client, args=(k,)) for k in range(clients)]
    start = time.perf_counter()
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    wall_s = time.perf_counter() - start
    ms = np.array(latencies) if latencies else np.array([np.nan])
    return {
        "clients": clients,
        "seconds": round(wall_s, 1),
        "ok": len(latencies),
        "errors": errors,
        "throughput_rps": round(len(latencies) / wall_s, 1),
        "p50_ms": round(float(np.percentile(ms, 50)), 1),
        "p95_ms": round(float(np.percentile(ms, 95)), 1),
        "p99_ms": round(float(np.percentile(ms, 99)), 1),
        "max_ms": round(float(np.max(ms)), 1),
    }


def run(store: Path, url: str | None, workers: int, steps: list[int], step_s: float, out: Path) -> dict:
    frames, source = samples()
    uploads = [upload(s) for s in frames if s.frame.intrinsics is not None]  # the Cornell (640×480) frames
    env = {"GRASP_DETECTION_THREADS": "1"} if workers > 1 else {}  # one core per worker, not two threads each
    serving = nullcontext(None) if url else serve(store, workers=workers, env=env)
    with serving as served:
        target = url or served.url  # type: ignore[union-attr]
        rss_before = served.rss_mb() if isinstance(served, Served) else None
        with httpx.Client(base_url=target, timeout=30.0) as http:  # one request each, so that every worker is warm
            for files, data in uploads * workers:
                http.post("/grasp", files=files, data=data).raise_for_status()
        results = [_step(target, uploads, clients, step_s) for clients in steps]
        rss_after = served.rss_mb() if isinstance(served, Served) else None
    within = [r for r in results if r["p99_ms"] <= P99_TARGET_MS and not r["errors"]]
    server = url or f"uvicorn --workers {workers}" + (" (GRASP_DETECTION_THREADS=1)" if env else "")
    report = {
        "what": f"loopback POST /grasp load; server: {server}",
        "frames": source,
        "step_s": step_s,
        "steps": results,
        "throughput_rps_at_p99_within_250_ms": max((r["throughput_rps"] for r in within), default=None),
        "errors_total": sum(sum(r["errors"].values()) for r in results),
        "server_rss_mb": {"before": rss_before, "after": rss_after},
        "machine": machine(),
    }
    return write_report(report, out)


def main(argv: list[str] | None = None) -> int:
    parser = benchmark_parser(__doc__, "reports/load.json")
    parser.add_argument("--url", help="a running service to load instead of starting uvicorn")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--steps", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    parser.add_argument("--step-s", type=float, default=60.0)
    args = parser.parse_args(argv)
    report = run(args.store, args.url, args.workers, args.steps, args.step_s, args.out)
    for r in report["steps"]:
        print(
            f"{r['clients']:3d} clients: {r['throughput_rps']:6.1f} req/s  p50 {r['p50_ms']:6.1f}  "
            f"p99 {r['p99_ms']:6.1f} ms  errors {r['errors'] or 0}"
        )
    print(f"throughput at p99 ≤ 250 ms: {report['throughput_rps_at_p99_within_250_ms']} req/s; wrote {args.out}")
    return 0 if report["errors_total"] == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
