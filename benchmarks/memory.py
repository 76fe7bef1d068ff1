"""Memory benchmark (``make memory``): the service's resident size idle, and under 10,000 mixed requests; writes
reports/memory.json.

uvicorn serves the shipped default model in a child process (one worker). Its RSS is read when ``/ready`` first
answers (idle), then while two clients send a fixed, seeded mix: grasps on real frames (Cornell range images with
intrinsics, or Jacquard 1024² views without), grasps with client-chosen intrinsics (which key the ray cache),
refused uploads (random bytes, a header announcing 30000²), ``/health``, ``/ready``, ``/metrics``, ``/models`` and
unknown paths; every frame also with ``overlay=true`` and with ``Accept: image/png`` (one in five grasps draws an
overlay). The targets: idle ≤ 400 MB (issue #13), and the idle RSS after all requests within 10 % of the idle RSS
after start (issue #31; the RSS after the first 100 is reported too). The idle readings are taken with the clients
paused for ``IDLE_S``, long enough for the service's idle trim (app/api/memory.py): what the service keeps, not
which frames happen to be in flight. The RSS while busy is
sampled too (``busy_rss_mb``), at 1,000 requests and every 2,000.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import httpx
import numpy as np

from benchmarks.serving import Served, samples, serve, upload
from benchmarks.timing import benchmark_parser, machine, write_report
from tests.fuzz_inputs import png_claiming

#: Seconds the clients pause before an idle reading: past the service's idle-trim interval (5 s), as a user who
#: waits 15 s would read it.
IDLE_S = 15.0


def _requests(rng: np.random.Generator) -> list[tuple[str, str, dict]]:
    """The mix, as (method, path, httpx keyword arguments); about half are detections."""
    frames, _ = samples()
    grasps = [upload(s) for s in frames]
    mix: list[tuple[str, str, dict]] = [("POST", "/grasp", {"files": f, "data": d}) for f, d in grasps]
    for files, data in grasps:  # the overlay drawn on every frame (1024² ones included), in JSON and as a PNG
        mix.append(("POST", "/grasp", {"files": files, "data": {**data, "overlay": "true"}}))
        mix.append(("POST", "/grasp", {"files": files, "data": data, "headers": {"Accept": "image/png"}}))
    cornell = [(f, d) for f, d in grasps if "intrinsics" in d]
    for files, data in cornell[:1]:
        for k in range(20):  # other cameras' intrinsics: each a new ray-cache entry
            intrinsics = f"{520 + k},{520 + k},{319.5 - k},{239.5 + k}"
            mix.append(("POST", "/grasp", {"files": files, "data": {**data, "intrinsics": intrinsics}}))
    mix += [
        ("POST", "/grasp", {"files": {"rgb": ("r.png", rng.bytes(2048), "image/png")}}),
        ("POST", "/grasp", {"files": {"rgb": ("r.png", png_claiming(30000, 30000), "image/png")}}),
        ("GET", "/health", {}),
        ("GET", "/ready", {}),
        ("GET", "/metrics", {}),
        ("GET", "/models", {}),
        ("GET", "/no/such/path", {}),
    ]
    return mix


def run(store: Path, total: int, clients: int, random_seed: int, out: Path) -> dict:
    rng = np.random.default_rng(random_seed)
    mix = _requests(rng)

    def weight(path: str, kwargs: dict) -> float:
        if path != "/grasp":
            return 1.0
        drawn = "headers" in kwargs or kwargs.get("data", {}).get("overlay") == "true"
        return 0.5 if drawn else 4.0  # a frame's two drawn variants: one in five of its grasps

    weights = np.array([weight(path, kwargs) for _, path, kwargs in mix])
    order = rng.choice(len(mix), size=total, p=weights / weights.sum())
    statuses: dict[str, int] = {}
    checkpoints = sorted({1000, *range(2000, total + 1, 2000)})
    busy_rss: dict[int, float] = {}
    lock = threading.Lock()
    done = 0

    def client(served: Served, mine: np.ndarray) -> None:
        nonlocal done
        with httpx.Client(base_url=served.url, timeout=60.0) as http:
            for index in mine:
                method, path, kwargs = mix[index]
                status = http.request(method, path, **kwargs).status_code
                with lock:
                    key = f"{method} {path} {status}"
                    statuses[key] = statuses.get(key, 0) + 1
                    done += 1
                    if done in checkpoints:
                        busy_rss[done] = served.rss_mb()

    def send(served: Served, part: np.ndarray) -> None:
        threads = [threading.Thread(target=client, args=(served, part[k::clients])) for k in range(clients)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()

    with serve(store) as served:
        time.sleep(2.0)  # what start-up leaves once it is done
        idle_mb = served.rss_mb()
        start = time.perf_counter()
        send(served, order[:100])
        time.sleep(IDLE_S)
        after_100_mb = served.rss_mb()
        send(served, order[100:])
        seconds = time.perf_counter() - start - IDLE_S
        time.sleep(IDLE_S)
        after_all_mb = served.rss_mb()
    growth = (after_all_mb - after_100_mb) / after_100_mb
    kept = (after_all_mb - idle_mb) / idle_mb
    report = {
        "what": "uvicorn (1 worker) on the shipped default model; RSS of the server process, MB",
        "store": str(store),
        "frames": samples()[1],
        "requests": total,
        "clients": clients,
        "seed": random_seed,
        "seconds": round(seconds, 1),
        "idle_after_start_mb": idle_mb,
        "idle_after_100_mb": after_100_mb,
        f"idle_after_{total}_mb": after_all_mb,
        "growth_after_100_to_end": round(growth, 4),
        "growth_start_to_end": round(kept, 4),
        "busy_rss_mb": {str(n): mb for n, mb in sorted(busy_rss.items())},
        "targets": {"idle_mb_at_most": 400, "growth_at_most": 0.10, "kept_after_traffic_at_most": 0.10},
        "met": {"idle": idle_mb <= 400, "steady": abs(growth) <= 0.10, "kept": kept <= 0.10},
        "server_errors_5xx": sum(n for key, n in statuses.items() if key.rsplit(" ", 1)[1].startswith("5")),
        "statuses": dict(sorted(statuses.items())),
        "machine": machine(),
    }
    return write_report(report, out)


def main(argv: list[str] | None = None) -> int:
    parser = benchmark_parser(__doc__, "reports/memory.json")
    parser.add_argument("--requests", type=int, default=10_000)
    parser.add_argument("--clients", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    report = run(args.store, args.requests, args.clients, args.seed, args.out)
    print(
        f"idle {report['idle_after_start_mb']} MB; after 100 requests {report['idle_after_100_mb']} MB, after "
        f"{args.requests} {report[f'idle_after_{args.requests}_mb']} MB ({report['growth_after_100_to_end']:+.1%}, "
        f"{report['growth_start_to_end']:+.1%} on the start);"
        f" busy {report['busy_rss_mb']} MB; {report['server_errors_5xx']} × 5xx"
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
