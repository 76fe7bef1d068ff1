"""Returning freed heap to the OS: after a model load, and when the service goes idle after detections."""

from __future__ import annotations

import asyncio
import sys

import pytest

from app.api import memory


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="malloc_trim is glibc's")
def test_the_heap_is_trimmed_on_glibc() -> None:
    assert memory.release_unused_heap() is True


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
