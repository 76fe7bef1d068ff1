"""Giving the heap that start-up freed back to the operating system.

Loading the model (skops unpacks every tree's arrays, then scikit-learn copies them) and warming the detector
free far more than they keep, but glibc's allocator keeps freed memory mapped for reuse, so the resident size
stays at its peak. ``malloc_trim(0)`` returns the free pages; it costs milliseconds and is called after a model
is loaded (at start-up and after each switch of version) and, on a worker thread, when detections have run and
the service has then been idle for a while (:func:`trim_when_idle`), never inside a request. Elsewhere than glibc
(macOS, musl) it does nothing. reports/memory.json has the resident sizes the service keeps with it.

Each thread that allocates gets a malloc arena of its own (glibc makes up to eight per core), and a request runs
on several threads (the request's, the depth decoder's, the search's angle workers), so a burst of large frames
left its freed blocks spread over many arenas, where the idle trim did not return all of them: 1024² frames with
overlays kept the idle service 8–15 % above its start. With one arena (:func:`limit_heap_arenas`,
``GRASP_HEAP_ARENAS``) it came back to within 2 %, and a sequential client's latency did not change
(reports/memory.json).

Between those trims, a request's arrays should reuse the pages the previous request freed. By default glibc gives
each large array (above a threshold it raises as it sees them freed) its own ``mmap``, and unmaps it on free, so
every detection faulted its working set in afresh (each page zeroed by the kernel; the test counts the faults).
:func:`keep_freed_heap` raises the mmap threshold and the automatic trim threshold (``mallopt``), so that freed
arrays stay in the heap for the next request; the idle trim still returns them when the service is quiet.
"""

from __future__ import annotations

import asyncio
import gc
from collections.abc import Callable

from app.heap import M_ARENA_MAX, M_MMAP_THRESHOLD, M_TRIM_THRESHOLD, MALLOPT_MAX, malloc_trim, mallopt


def limit_heap_arenas(arenas: int) -> bool:
    """At most ``arenas`` malloc arenas for the process's threads (glibc's ``M_ARENA_MAX``); whether the C library
    took it. ``0`` leaves glibc's own limit (eight per core). Called before the service's threads allocate: a
    thread that already has an arena keeps it."""
    return arenas > 0 and mallopt(M_ARENA_MAX, arenas)


def keep_freed_heap(mmap_threshold_bytes: int) -> bool:
    """Serve allocations below ``mmap_threshold_bytes`` from the heap, and keep what they free mapped until an
    explicit trim (:func:`release_unused_heap`); whether the C library took it (glibc only). ``0`` leaves
    glibc's own dynamic threshold alone."""
    if mmap_threshold_bytes <= 0:
        return False
    # The automatic trim at free() would otherwise undo it: keep up to 4 thresholds' worth at the heap's top.
    trimmed = mallopt(M_TRIM_THRESHOLD, min(4 * mmap_threshold_bytes, MALLOPT_MAX))
    return mallopt(M_MMAP_THRESHOLD, mmap_threshold_bytes) and trimmed


def release_unused_heap() -> bool:
    """Collect garbage, then return free heap pages to the OS; whether the C library could."""
    gc.collect()
    return malloc_trim()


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
