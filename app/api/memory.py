"""Giving the heap that start-up freed back to the operating system.

Loading the model (skops unpacks every tree's arrays, then scikit-learn copies them) and warming the detector
free far more than they keep, but glibc's allocator keeps freed memory mapped for reuse, so the resident size
stays at its peak. ``malloc_trim(0)`` returns the free pages; it costs milliseconds and is called after a model
is loaded (at start-up and after each switch of version) and, on a worker thread, when detections have run and
the service has then been idle for a while (:func:`trim_when_idle`), never inside a request. Elsewhere than glibc
(macOS, musl) it does nothing. reports/memory.json has the resident sizes the service keeps with it.
"""

from __future__ import annotations

import asyncio
import ctypes
import ctypes.util
import gc
from collections.abc import Callable
from functools import cache


@cache
def _malloc_trim() -> ctypes._CFuncPtr | None:  # type: ignore[name-defined]
    name = ctypes.util.find_library("c")
    try:
        return getattr(ctypes.CDLL(name), "malloc_trim", None) if name else None
    except OSError:
        return None


def release_unused_heap() -> bool:
    """Collect garbage, then return free heap pages to the OS; whether the C library could."""
    gc.collect()
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True


async def trim_when_idle(detections: Callable[[], tuple[int, int]], interval_s: float) -> None:
    """Every ``interval_s``: when detections finished since the last look and none runs or waits now, release
    the heap a detection's arrays freed (``detections()`` gives (finished so far, running or waiting)). Runs
    until cancelled."""
    trimmed_at = detections()[0]
    while True:
        await asyncio.sleep(interval_s)
        finished, busy = detections()
        if finished != trimmed_at and busy == 0:
            await asyncio.to_thread(release_unused_heap)
            trimmed_at = finished
