"""Measure the image and a container of it, and write ``reports/container.json``.

    .venv/bin/python deploy/measure.py [--engine podman] [--cold] [--compose] [--lb-url http://127.0.0.1:8000]

Build times (``make image`` once to catch up with the working tree, then again, all cached; after an edit to the
code, in a copy of the build context with one comment added to ``app/__init__.py``; with ``--cold``,
``--no-cache``, the base image present), the images' sizes, a container's start → ``/ready`` time (three starts),
its memory once it has served (the uvicorn process's RSS and the container's figure from ``<engine> stats``), and
``POST /grasp`` latencies on Cornell's pcd0100 from a keep-alive client: to the container, to the same code served
from ``.venv`` on this machine just after, and, with ``--lb-url``, through the compose stack's load balancer;
``--compose`` restarts the stack on a new model_store volume and trains through it first. Needs
../shared/data/cornell. Figures a run does not measure (the cold build, the stack) keep their last values.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
CORNELL = ROOT.parent / "shared" / "data" / "cornell"
IMAGE = "grasp-rectangle-service:latest"
LB_IMAGE = "grasp-rectangle-lb:latest"
REQUESTS = 30


def sh(*args: str, timeout: float = 1800, cwd: Path = ROOT) -> str:
    result = subprocess.run(args, capture_output=True, text=True, timeout=timeout, cwd=cwd)
    if result.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed ({result.returncode}):\n{(result.stdout + result.stderr)[-3000:]}")
    return result.stdout


def make_settings(engine: str | None) -> dict[str, str]:
    """The Makefile's engine, flags and base image (``make container-flags``)."""
    out = sh("make", "-s", "--no-print-directory", "container-flags", *([f"ENGINE={engine}"] if engine else []))
    return dict(line.split("=", 1) for line in out.splitlines() if "=" in line)


def timed(*args: str, cwd: Path = ROOT) -> float:
    start = time.perf_counter()
    sh(*args, cwd=cwd)
    return round(time.perf_counter() - start, 1)


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def wait_ready(url: str, limit_s: float = 120) -> float:
    start = time.perf_counter()
    with httpx.Client(base_url=url, timeout=5) as client:
        while time.perf_counter() - start < limit_s:
            try:
                if client.get("/ready").status_code == 200:
                    return round(time.perf_counter() - start, 2)
            except httpx.TransportError:
                pass
            time.sleep(0.05)
    raise SystemExit(f"{url}/ready not 200 after {limit_s} s")


def grasp_latencies(url: str) -> dict[str, object]:
    """``REQUESTS`` posts of pcd0100 on one keep-alive connection, after one not counted."""
    files = {
        "rgb": ("r.png", (CORNELL / "pcd0100r.png").read_bytes(), "image/png"),
        "depth": ("d.tiff", (CORNELL / "pcd0100d.tiff").read_bytes(), "image/tiff"),
    }
    data = {"intrinsics": "kinect_v1", "depth_kind": "range"}
    wall, server, upstreams = [], [], Counter()
    load_before = os.getloadavg()[0]  # the machine is shared: what else ran shows here
    with httpx.Client(base_url=url, timeout=60) as client:
        client.post("/grasp", files=files, data=data).raise_for_status()
        for _ in range(REQUESTS):
            start = time.perf_counter()
            response = client.post("/grasp", files=files, data=data)
            wall.append((time.perf_counter() - start) * 1000)
            response.raise_for_status()
            assert response.json()["best"] is not None
            server.append(response.json()["timings_ms"]["total"])
            upstreams[response.headers.get("x-upstream", "-")] += 1
    quantiles = statistics.quantiles(wall, n=10)
    return {
        "requests": REQUESTS,
        "wall_ms": {
            "p50": round(statistics.median(wall), 1),
            "p90": round(quantiles[8], 1),
            "min": round(min(wall), 1),
            "max": round(max(wall), 1),
        },
        "server_total_ms_p50": round(statistics.median(server), 1),
        "load_average_1m": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        **({"by_upstream": dict(upstreams)} if "-" not in upstreams else {}),
    }


def container_memory(engine: list[str], name: str) -> dict[str, object]:
    usage = sh(*engine, "stats", "--no-stream", "--format", "{{.MemUsage}}", name).strip()
    top = [line.split(None, 2) for line in sh(*engine, "top", name, "pid", "rss", "args").splitlines()[1:]]
    uvicorn = next(int(rss) for _, rss, args in top if "bin/uvicorn" in args and not args.startswith("tini"))
    return {"uvicorn_rss_mib": round(uvicorn / 1024), "stats_mem_usage": usage}


def measure_builds(settings: dict[str, str], cold: bool) -> dict[str, float]:
    engine = [settings["ENGINE"], *settings["ENGINE_FLAGS"].split()]
    builds = {}
    if cold:
        base = f"BASE_IMAGE={settings['BASE_IMAGE']}"
        flags = [*settings["BUILD_FLAGS"].split(), "--build-arg", base, "--no-cache", "-t", IMAGE, "."]
        builds["cold_no_cache_s"] = timed(*engine, "build", *flags)
    # Once to catch up with the working tree (the code may have changed since the last build), then timed: all cached.
    builds["catch_up_make_image_s"] = timed("make", "image", f"ENGINE={settings['ENGINE']}")
    builds["cached_make_image_s"] = timed("make", "image", f"ENGINE={settings['ENGINE']}")
    with tempfile.TemporaryDirectory() as scratch:
        context = Path(scratch) / "context"
        shutil.copytree(ROOT, context, ignore=shutil.ignore_patterns(".git", ".venv*", "reports", "__pycache__"))
        with (context / "app" / "__init__.py").open("a") as init:
            init.write("# a code edit, for the rebuild's timing\n")
        edited = "grasp-rectangle-service:measure-edit"
        builds["after_code_edit_s"] = timed(
            "make", "image", f"ENGINE={settings['ENGINE']}", f"IMAGE={edited}", cwd=context
        )
        sh(*engine, "rmi", edited)
    return builds


def ready_by_upstream(client: httpx.Client, polls: int = 20) -> dict[str, str]:
    """The model version each replica behind the load balancer serves (``/ready``, ``polls`` times)."""
    seen = {}
    for _ in range(polls):
        response = client.get("/ready")
        seen[response.headers.get("x-upstream", "-")] = response.json().get("model_version")
    return seen


def measure_compose(settings: dict[str, str], lb_url: str) -> dict[str, object]:
    """``make compose-up`` on a new model_store volume, until the load balancer's ``/ready`` answers; which
    replicas answer and what the store holds; a fast ``/train`` job through the load balancer, until both replicas
    serve its version; then the shipped version activated again. Leaves the stack up."""
    make = ["make", f"ENGINE={settings['ENGINE']}"]
    engine = [settings["ENGINE"], *settings["ENGINE_FLAGS"].split()]
    sh(*make, "compose-down")
    subprocess.run([*engine, "volume", "rm", "grasp_model_store"], capture_output=True, timeout=60)
    start = time.perf_counter()
    sh(*make, "compose-up")
    out: dict[str, object] = {
        "make_compose_up_to_lb_ready_s": round(time.perf_counter() - start + wait_ready(lb_url), 1)
    }
    with httpx.Client(base_url=lb_url, timeout=30) as client:
        out["ready_by_upstream"] = ready_by_upstream(client)
        out["new_volume_models"] = {m["name"]: m["active_version"] for m in client.get("/models").json()["models"]}
        shipped_version = str(out["new_volume_models"]["grasp-forest"])  # the rollback target after the job
        config = {"search_rounds": 0, "ranking_folds": 0, "cv_folds": 2, "forest": {"n_estimators": 16}}
        body = {"dataset_path": "/data/cornell", "config": config}
        accepted = client.post("/train", json=body)
        accepted.raise_for_status()
        job_url = accepted.json()["status_url"]
        while (job := client.get(job_url).json())["state"] not in ("succeeded", "failed", "cancelled"):
            time.sleep(2)
        ended = time.perf_counter()
        while (
            set((served := ready_by_upstream(client, 6)).values()) != {job.get("version")}
            and time.perf_counter() < ended + 60
        ):
            time.sleep(0.2)
        out["train_job"] = {
            "request": body,
            "state": job["state"],
            "version": job.get("version"),
            "started_at": job.get("started_at"),
            "ended_at": job.get("ended_at"),
            "cross_validation_mean_accuracy": (job.get("cross_validation") or {}).get("mean", {}).get("accuracy"),
            "both_replicas_serve_it_within_s": round(time.perf_counter() - ended, 1),
            "ready_by_upstream_after": served,
        }
        shipped = client.post(f"/models/grasp-forest/{shipped_version}/activate")
        out["rollback_to_shipped"] = {"version": shipped_version, "status": shipped.status_code}
        # The latencies measured next should not share the cores with the replicas loading it.
        deadline = time.perf_counter() + 60
        while set(ready_by_upstream(client, 6).values()) != {shipped_version} and time.perf_counter() < deadline:
            time.sleep(0.2)
        time.sleep(2)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--engine", default=None, help="docker or podman (default: what the Makefile picks)")
    parser.add_argument("--cold", action="store_true", help="also time a build with no layer cache")
    parser.add_argument("--lb-url", default=None, help="the compose stack's load balancer, when it is up")
    parser.add_argument("--compose", action="store_true", help="(re)start the stack on a new volume, train through it")
    args = parser.parse_args()
    settings = make_settings(args.engine)
    engine = settings["ENGINE"]
    cmd = [engine, *settings["ENGINE_FLAGS"].split()]
    run_flags = settings["RUN_FLAGS"].split()

    versions = {"engine": sh(engine, "--version").strip()}
    if engine == "podman":
        versions["runc"] = sh("runc", "--version").splitlines()[0]
        tool = ROOT / ".venv-tools" / "bin" / "podman-compose"
        if tool.exists():
            versions["podman_compose"] = sh(str(tool), "--version").splitlines()[0]
    report: dict[str, object] = {
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "produced_by": " ".join(["deploy/measure.py", *sys.argv[1:]]),
        "machine": {"cores": os.cpu_count(), "kernel": platform.release(), "load_average_1m": os.getloadavg()[0]},
        "versions": versions,
        "base_image": settings["BASE_IMAGE"],
        "builds": measure_builds(settings, args.cold),
        "image_size_mb": {
            image: round(int(sh(*cmd, "image", "inspect", "--format", "{{.Size}}", image)) / 1e6)
            for image in (IMAGE, LB_IMAGE, settings["BASE_IMAGE"])
        },
    }

    starts, name = [], "grasp-measure"
    for attempt in range(3):
        port = free_port()
        sh(*cmd, "rm", "-f", name)
        start = time.perf_counter()
        sh(*cmd, "run", "-d", "--name", name, *run_flags, "-p", f"127.0.0.1:{port}:8000", IMAGE)
        wait_ready(f"http://127.0.0.1:{port}")
        starts.append(round(time.perf_counter() - start, 2))
        if attempt < 2:
            sh(*cmd, "rm", "-f", name)
    report["start_to_ready_s"] = {"runs": starts, "median": statistics.median(starts)}
    latency = {}
    try:
        latency["container"] = grasp_latencies(f"http://127.0.0.1:{port}")
        report["memory_after_requests"] = container_memory(cmd, name)
    finally:
        sh(*cmd, "rm", "-f", name)

    host_port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("GRASP_")}
    uvicorn = ROOT / ".venv" / "bin" / "uvicorn"
    server = subprocess.Popen(
        [str(uvicorn), "--factory", "app.main:create_app", "--port", str(host_port), "--log-level", "warning"],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        wait_ready(f"http://127.0.0.1:{host_port}")
        latency["host_venv_same_code"] = grasp_latencies(f"http://127.0.0.1:{host_port}")
    finally:
        server.terminate()
        server.wait(timeout=30)
    if args.compose:
        report["compose"] = measure_compose(settings, args.lb_url or "http://127.0.0.1:8000")
    if args.lb_url or args.compose:
        latency["compose_lb_2_replicas"] = grasp_latencies(args.lb_url or "http://127.0.0.1:8000")
    report["grasp_latency"] = latency

    out = ROOT / "reports" / "container.json"
    merged = json.loads(out.read_text()) if out.exists() else {}
    runs = [*merged.pop("runs", []), {"date": report["date"], "produced_by": report["produced_by"]}]
    for key, value in report.items():  # a figure this run did not measure (the cold build) keeps its last value
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    out.write_text(json.dumps({**merged, "runs": runs}, indent=2) + "\n")
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
