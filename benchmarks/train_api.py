"""``/train`` against a running service: ``/grasp`` latency idle and while a training job runs, the job's stages,
and a rollback (writes reports/train_api/demo.json).

Start the service on a copy of the store first, so the demo's version does not land in the repository's::

    cp -r model_store /tmp/demo_store
    GRASP_MODEL_STORE_DIR=/tmp/demo_store GRASP_DATA_ROOTS=../shared/data GRASP_API_KEY=change-me \\
      .venv/bin/uvicorn --factory app.main:create_app --port 8012 &
    python -m benchmarks.train_api --url http://127.0.0.1:8012 --key change-me

It trains ``grasp-forest`` on ``../shared/data/cornell`` (the default config), sends pcd0100 to ``/grasp`` ten at a
time while the job runs, waits for ``/ready`` to name the job's version (no restart), then activates the version
that was active before (the rollback) and waits for ``/ready`` to name that one again.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import httpx

from benchmarks.timing import SHARED_DATA


def _grasp_ms(client: httpx.Client, files: dict, requests: int) -> dict:
    times, versions = [], set()
    for _ in range(requests):
        start = time.perf_counter()
        response = client.post("/grasp", files=files, data={"intrinsics": "kinect_v1", "depth_kind": "range"})
        times.append((time.perf_counter() - start) * 1e3)
        response.raise_for_status()
        versions.add(response.json()["model_version"])
    return {"p50_ms": round(statistics.median(times), 1), "requests": requests, "versions": sorted(versions)}


def _ready_on(client: httpx.Client, version: str | None, timeout_s: float = 30.0) -> dict:
    """``/ready`` once it names ``version`` (the replica follows the pointer by itself), with how long that took."""
    start = time.monotonic()
    while True:
        ready = client.get("/ready").json()
        if ready.get("model_version") == version or time.monotonic() - start > timeout_s:
            return {**ready, "seconds_until_serving": round(time.monotonic() - start, 2)}
        time.sleep(0.1)


def run(url: str, key: str, out: Path) -> dict:
    cornell = SHARED_DATA / "cornell"
    files = {
        "rgb": ("r.png", (cornell / "pcd0100r.png").read_bytes(), "image/png"),
        "depth": ("d.tiff", (cornell / "pcd0100d.tiff").read_bytes(), "image/tiff"),
    }
    headers = {"X-API-Key": key}
    client = httpx.Client(base_url=url, timeout=60)
    report: dict = {"ready_before": client.get("/ready").json()}
    before = report["ready_before"]["model_version"]
    _grasp_ms(client, files, 3)
    report["grasp_idle"] = _grasp_ms(client, files, 30)
    body = {"dataset_paths": [str(cornell)], "name": "grasp-forest", "config": {}, "activate": True}
    response = client.post("/train", headers=headers, json=body)
    report["post_train"] = {"status": response.status_code, "body": response.json()}
    job_id = response.json()["job_id"]
    polls, during, start = [], [], time.monotonic()
    while True:
        job = client.get(f"/train/{job_id}").json()
        polls.append({"t_s": round(time.monotonic() - start, 1), "state": job["state"], "stage": job["stage"]})
        if job["state"] in ("succeeded", "failed", "cancelled"):
            break
        if job["state"] == "running":
            during.append(_grasp_ms(client, files, 10)["p50_ms"])
        else:
            time.sleep(1)
    report["job"] = {k: job[k] for k in ("state", "version", "stages", "started_at", "ended_at", "error")}
    report["stages_seen"] = sorted({p["stage"] for p in polls if p["stage"]}, key=job["stages"].index)
    report["grasp_during_job"] = {
        "p50_ms_median_over_windows": round(statistics.median(during), 1) if during else None,
        "windows_of_10": len(during),
    }
    report["ready_after_job"] = _ready_on(client, job["version"])
    response = client.post(f"/models/grasp-forest/{before}/activate", headers=headers)
    report["rollback"] = {"status": response.status_code, "body": response.json()}
    report["ready_after_rollback"] = _ready_on(client, before)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n")
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default="http://127.0.0.1:8012")
    parser.add_argument("--key", default="change-me")
    parser.add_argument("--out", type=Path, default=Path("reports/train_api/demo.json"))
    args = parser.parse_args(argv)
    report = run(args.url, args.key, args.out)
    keys = ("grasp_idle", "grasp_during_job", "job", "ready_after_job", "rollback", "ready_after_rollback")
    print(json.dumps({k: report[k] for k in keys}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
