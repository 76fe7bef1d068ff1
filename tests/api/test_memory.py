"""Returning freed heap to the OS: after a model load, and when the service goes idle after detections."""

from __future__ import annotations

import asyncio
import subprocess
import sys

import pytest

from app.api import memory


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="malloc_trim is glibc's")
def test_the_heap_is_trimmed_on_glibc() -> None:
    assert memory.release_unused_heap() is True


_FAULTS_PER_ROUND = """
import resource, sys
import numpy as np
from app.api.memory import keep_freed_heap
if sys.argv[1] == "keep":
    assert keep_freed_heap(32 * 2**20)
def one_round():  # a request's arrays, 1-16 MiB each
    arrays = [np.ones(mib * 2**20 // 8) for mib in (1, 2, 4, 8, 16, 3, 5)]
    del arrays
for _ in range(5):
    one_round()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(10):
    one_round()
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 10)
"""


def _page_faults_per_round(mode: str) -> float:
    done = subprocess.run([sys.executable, "-c", _FAULTS_PER_ROUND, mode], capture_output=True, text=True, check=True)
    return float(done.stdout)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="mallopt is glibc's")
def test_kept_heap_serves_the_next_rounds_arrays_without_page_faults() -> None:
    """Each round touches 9,984 pages; glibc's defaults fault a share of them in afresh every round."""
    assert _page_faults_per_round("keep") < 50
    assert _page_faults_per_round("default") > 500


def test_a_zero_threshold_leaves_the_allocator_alone() -> None:
    assert memory.keep_freed_heap(0) is False


def test_an_idle_service_trims_once_after_detections(monkeypatch: pytest.MonkeyPatch) -> None:
    trims: list[int] = []
    # (finished detections, running or waiting) at each look: idle, busy, busy, idle after 3, idle, idle after 4.
    looks = iter([(0, 0), (0, 0), (1, 1), (2, 1), (3, 0), (3, 0), (4, 0)])
    state = {"now": (0, 0)}

    class LooksExhaustedError(Exception):
        pass

    def detections() -> tuple[int, int]:
        state["now"] = next(looks, None) or (-1, -1)
        if state["now"] == (-1, -1):
            raise LooksExhaustedError
        return state["now"]

    monkeypatch.setattr(memory, "release_unused_heap", lambda: trims.append(state["now"][0]) or True)

    async def scenario() -> None:
        task = asyncio.create_task(memory.trim_when_idle(detections, interval_s=0.001))
        with pytest.raises(LooksExhaustedError):  # the looks run out: the loop has seen them all
            await task

    asyncio.run(scenario())
    assert trims == [3, 4]  # not while busy, not twice for the same detections


#: The service started in a child process (its own allocator), detections on the request threads and their
#: helpers, then glibc's count of arenas.
_ARENAS_AFTER_REQUESTS = """
import sys, tempfile
from pathlib import Path
import cv2, numpy as np
from fastapi.testclient import TestClient
from app.config import Settings
from app.heap import malloc_info
from app.main import create_app
from app.store import ModelStore
from tests.factories import make_grasp_model, make_scene
store = Path(tempfile.mkdtemp())
app = create_app(Settings(model_store_dir=store, heap_arenas=int(sys.argv[1])))  # first, as uvicorn's factory
ModelStore(store).publish("grasp-forest", make_grasp_model(1), {"note": "arena test"})
scene = make_scene(seed=600, n_objects=1)
rgb = cv2.imencode(".png", scene.sample.frame.rgb)[1].tobytes()
depth = cv2.imencode(".png", np.nan_to_num(scene.sample.frame.depth_m * 1000).astype(np.uint16))[1].tobytes()
with TestClient(app) as client:
    for _ in range(6):
        files = {"rgb": ("r.png", rgb, "image/png"), "depth": ("d.png", depth, "image/png")}
        assert client.post("/grasp", files=files, data={"intrinsics": "kinect_v1", "overlay": "true"}).status_code < 500
print(malloc_info().count("<heap nr="))
"""


def _arenas_after_requests(arenas: int) -> int:
    done = subprocess.run(
        [sys.executable, "-c", _ARENAS_AFTER_REQUESTS, str(arenas)], capture_output=True, text=True, check=True
    )
    return int(done.stdout.split()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="malloc arenas are glibc's")
def test_the_service_threads_share_one_arena() -> None:
    """Issue #31, defect 4: with an arena per thread, a burst of large frames left freed heap in arenas the idle
    trim did not return (22 % above the start after 330 requests); the service now keeps to one."""
    assert _arenas_after_requests(1) == 1
    assert _arenas_after_requests(0) > 1  # glibc's default, for contrast: the threads made arenas of their own


def test_a_zero_arena_limit_leaves_the_allocator_alone() -> None:
    assert memory.limit_heap_arenas(0) is False
