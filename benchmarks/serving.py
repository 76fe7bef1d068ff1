"""The service as the benchmarks drive it: uvicorn in a child process on a free loopback port, and the uploads
of a few real frames (Cornell and Jacquard when ``../shared/data`` is present, a synthetic frame otherwise)."""

from __future__ import annotations

import io
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import cv2
import httpx
import numpy as np
import psutil
import tifffile

from app.core.rgbd import CameraIntrinsics, depth_to_range
from app.datasets.cornell import CornellDataset
from app.datasets.jacquard import JacquardDataset
from app.datasets.sample import GraspSample
from app.datasets.synthetic import generate_scene
from benchmarks.timing import SHARED_DATA

FRAMES = ("pcd0100", "pcd0125", "pcd0150")
JACQUARD_VIEWS = ("2f486fc43af412df22ebff72a57eff4/0", "e35c7e8c9f85cac42a2f0bc2931a19e/0")


def samples() -> tuple[list[GraspSample], str]:
    """A few frames to post, and where they come from."""
    cornell = SHARED_DATA / "cornell"
    if cornell.is_dir():
        dataset = CornellDataset(cornell)
        found, source = [dataset.load(s) for s in FRAMES], f"cornell {', '.join(FRAMES)}"
        jacquard = SHARED_DATA / "jacquard-more"
        if jacquard.is_dir():
            views = JacquardDataset(jacquard)
            found += [views.load(v) for v in JACQUARD_VIEWS if v in views.sample_ids]
            source += f"; jacquard {', '.join(JACQUARD_VIEWS)} (1024x1024, no intrinsics)"
        return found, source
    rng = np.random.default_rng(0)
    scene = generate_scene(rng, intrinsics=CameraIntrinsics.preset("kinect_v1"), n_objects=1)
    return [scene.sample], "synthetic 640x480"


def upload(sample: GraspSample) -> tuple[dict, dict]:
    """The multipart files and form fields a user posts for ``sample``: for Cornell the range TIFF with
    ``intrinsics=kinect_v1`` and ``depth_kind=range``; for Jacquard camera z and no intrinsics."""
    frame = sample.frame
    assert frame.depth_m is not None
    rgb = cv2.imencode(".png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))[1].tobytes()
    buffer = io.BytesIO()
    if frame.intrinsics is None:
        tifffile.imwrite(buffer, np.nan_to_num(frame.depth_m, nan=0.0))
        data = {"depth_kind": "z"}
    else:
        tifffile.imwrite(buffer, depth_to_range(frame.depth_m, frame.intrinsics))
        data = {"intrinsics": "kinect_v1", "depth_kind": "range"}
    files = {"rgb": ("r.png", rgb, "image/png"), "depth": ("d.tiff", buffer.getvalue(), "image/tiff")}
    return files, data


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class Served:
    """A running service: its URL and its uvicorn process."""

    url: str
    process: psutil.Process

    def rss_mb(self) -> float:
        """Resident memory of the server and its workers, MB."""
        processes = [self.process, *self.process.children(recursive=True)]
        return round(sum(p.memory_info().rss for p in processes if p.is_running()) / 2**20, 1)


@contextmanager
def serve(
    store: Path,
    *,
    workers: int = 1,
    env: dict[str, str] | None = None,
    timeout_s: float = 60.0,
    cwd: Path | None = None,
) -> Iterator[Served]:
    """uvicorn on ``store``'s default model, until the block ends; waits for ``/ready``. ``cwd``: a checkout whose
    ``app`` to serve (another commit's, in a git worktree), instead of this one's."""
    port = free_port()
    served_store = str(Path(store).resolve())  # absolute: the server may run in another checkout
    environment = {**os.environ, "GRASP_MODEL_STORE_DIR": served_store, "GRASP_LOG_LEVEL": "WARNING", **(env or {})}
    command = [sys.executable, "-m", "uvicorn", "--factory", "app.main:create_app", "--port", str(port)]
    command += ["--log-level", "warning", "--workers", str(workers)]
    server = subprocess.Popen(command, env=environment, cwd=cwd)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + timeout_s
        with httpx.Client(base_url=url, timeout=5.0) as client:
            while True:
                try:
                    if client.get("/ready").status_code == 200:
                        break
                except httpx.TransportError:
                    pass
                if time.monotonic() > deadline or server.poll() is not None:
                    raise RuntimeError("the service did not become ready")
                time.sleep(0.1)
        yield Served(url, psutil.Process(server.pid))
    finally:
        server.terminate()
        server.wait(timeout=30)
