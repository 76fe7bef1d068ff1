"""The service's image end to end (README, "Container and compose"): ``make image`` builds it (the layer cache makes
a rebuild take seconds), a container of it starts on a free port, and ``/ready``, the image's HEALTHCHECK and a
``POST /grasp`` answer as they do outside a container.

Skipped where no container engine is found (a docker daemon that answers, or podman) and with
``GRASP_SKIP_CONTAINER_TEST=1``. The first build on a machine takes minutes (the dependencies); later ones reuse
every layer before the code.
"""

from __future__ import annotations

import io
import os
import shutil
import socket
import subprocess
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import httpx
import numpy as np
import pytest

from tests.factories import make_scene

ROOT = Path(__file__).resolve().parents[1]
IMAGE = "grasp-rectangle-service:latest"  # what `make image` tags
NUMBA_CACHE = "/var/cache/grasp/numba"  # the Dockerfile's NUMBA_CACHE_DIR
BUILD_TIMEOUT_S = 1800
READY_TIMEOUT_S = 120


def _engine() -> str | None:
    """docker when its daemon answers (its CLI alone does not count), else podman when installed: the Makefile's
    choice."""
    if shutil.which("docker"):
        try:
            if subprocess.run(["docker", "info"], capture_output=True, timeout=20).returncode == 0:
                return "docker"
        except subprocess.TimeoutExpired:
            pass
    return "podman" if shutil.which("podman") else None


# Read when the module is imported: the autouse fixture clears GRASP_* before each test runs.
SKIPPED_BY_ENV = os.environ.get("GRASP_SKIP_CONTAINER_TEST", "") not in ("", "0")
ENGINE = None if SKIPPED_BY_ENV else _engine()

pytestmark = [
    pytest.mark.skipif(SKIPPED_BY_ENV, reason="GRASP_SKIP_CONTAINER_TEST is set"),
    pytest.mark.skipif(
        not SKIPPED_BY_ENV and ENGINE is None, reason="no container engine (a docker daemon that answers, or podman)"
    ),
]


@dataclass(frozen=True)
class Container:
    engine: list[str]  # the engine and its global flags
    name: str
    url: str

    def run(self, *args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
        return subprocess.run([*self.engine, *args], capture_output=True, text=True, timeout=timeout)

    def logs(self) -> str:
        result = self.run("logs", self.name)
        return (result.stdout + result.stderr)[-4000:]

    def running(self) -> bool:
        result = self.run("inspect", "--format", "{{.State.Running}}", self.name)
        return result.stdout.strip() == "true"


def _make(*args: str, timeout: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["make", "--no-print-directory", *args, f"ENGINE={ENGINE}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _wait_ready(container: Container, client: httpx.Client) -> float:
    """Seconds until ``/ready`` is 200; fails with the container's log if it stops or the time runs out."""
    start = time.monotonic()
    while time.monotonic() - start < READY_TIMEOUT_S:
        try:
            if client.get("/ready").status_code == 200:
                return time.monotonic() - start
        except httpx.TransportError:
            pass
        if not container.running():
            pytest.fail(f"the container stopped before /ready:\n{container.logs()}")
        time.sleep(0.2)
    pytest.fail(f"/ready not 200 after {READY_TIMEOUT_S} s:\n{container.logs()}")


@pytest.fixture(scope="module")
def container() -> Iterator[Container]:
    """The image built by ``make image`` and started on a free loopback port; removed afterwards, however the
    tests end."""
    assert ENGINE is not None
    built = _make("image", timeout=BUILD_TIMEOUT_S)
    assert built.returncode == 0, f"make image failed:\n{(built.stdout + built.stderr)[-6000:]}"
    flags = _make("-s", "container-flags", timeout=60)
    assert flags.returncode == 0, flags.stderr
    settings = dict(line.split("=", 1) for line in flags.stdout.splitlines() if "=" in line)
    port = _free_port()
    engine = [ENGINE, *settings["ENGINE_FLAGS"].split()]
    box = Container(engine, f"grasp-test-{uuid.uuid4().hex[:10]}", f"http://127.0.0.1:{port}")
    try:
        run_flags = settings["RUN_FLAGS"].split()
        started = box.run("run", "-d", "--name", box.name, *run_flags, "-p", f"127.0.0.1:{port}:8000", IMAGE)
        assert started.returncode == 0, f"{ENGINE} run failed:\n{started.stderr[-4000:]}"
        yield box
    finally:
        box.run("rm", "-f", box.name)


@pytest.fixture(scope="module")
def client(container: Container) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=container.url, timeout=60) as http:
        _wait_ready(container, http)
        yield http


def _assert_grasp(response: httpx.Response) -> None:
    assert response.status_code == 200, response.text
    best = response.json()["best"]
    assert best is not None
    assert {"x", "y", "angle_rad", "opening_px", "jaw_px", "probability"} <= best.keys()
    assert 0.0 <= best["probability"] <= 1.0


def test_ready_names_the_shipped_model(client: httpx.Client) -> None:
    body = client.get("/ready").json()
    assert body["ready"] is True
    assert body["model"] == "grasp-forest"


def test_a_cornell_frame_gets_a_grasp(client: httpx.Client, cornell_dir: Path) -> None:
    """pcd0100 as a Cornell user sends it (README, "Asking for a grasp"); skipped without ../shared/data."""
    files = {
        "rgb": ("r.png", (cornell_dir / "pcd0100r.png").read_bytes(), "image/png"),
        "depth": ("d.tiff", (cornell_dir / "pcd0100d.tiff").read_bytes(), "image/tiff"),
    }
    _assert_grasp(client.post("/grasp", files=files, data={"intrinsics": "kinect_v1", "depth_kind": "range"}))


def test_a_synthetic_frame_gets_a_grasp(client: httpx.Client) -> None:
    """A seeded scene from tests/factories.py: the check that runs where the real data is absent."""
    frame = make_scene(seed=3, n_objects=1).sample.frame
    ok, png = cv2.imencode(".png", np.ascontiguousarray(frame.rgb[..., ::-1]))
    assert ok
    depth = io.BytesIO()
    np.save(depth, frame.depth_m.astype(np.float32))
    files = {
        "rgb": ("rgb.png", png.tobytes(), "image/png"),
        "depth": ("depth.npy", depth.getvalue(), "application/octet-stream"),
    }
    _assert_grasp(client.post("/grasp", files=files, data={"intrinsics": "kinect_v1", "depth_kind": "z"}))


def test_the_image_is_healthy_non_root_and_its_numba_cache_complete(container: Container, client: httpx.Client) -> None:
    """After the requests above: the HEALTHCHECK (on /ready) passes, the service does not run as root, and numba
    wrote nothing to its cache (every kernel a request uses was compiled into the image)."""
    assert ENGINE is not None
    if ENGINE == "podman":
        check = container.run("healthcheck", "run", container.name)
        assert check.returncode == 0, check.stdout + check.stderr
    else:  # docker runs the check itself, every 10 s once the start period is over
        deadline = time.monotonic() + 90
        while (health := container.run("inspect", "--format", "{{.State.Health.Status}}", container.name)).stdout:
            if health.stdout.strip() == "healthy":
                break
            assert time.monotonic() < deadline, f"health: {health.stdout.strip()}"
            time.sleep(2)
    uid = container.run("exec", container.name, "id", "-u")
    assert uid.returncode == 0 and uid.stdout.strip() != "0", uid.stdout + uid.stderr
    changed = container.run("diff", container.name).stdout.splitlines()
    written = [line for line in changed if line.startswith("A ") and line[2:].startswith(NUMBA_CACHE + "/")]
    assert not written, f"numba compiled at run time: {written}"
