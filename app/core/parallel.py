"""One frame's work spread over the machine's cores: a small shared thread pool for the detector's hot loops.

The hot loops are OpenCV calls, numpy array passes and the compiled kernels of :mod:`app.core.compiled`, all of
which release the GIL, so threads run them side by side. The calling thread always takes part (on a 2-core machine
the pool holds one worker), and a task never submits to the pool itself: a worker that waited on the pool could
deadlock it, so calls made from inside a worker run serially. Requests share the pool: a task it has not started
when its caller is free is run by the caller instead, so one request's work never waits behind another's.

Results never depend on the split: each task writes its own outputs, and callers combine them in a fixed order.
``set_threads(1)`` makes everything serial (as do machines with one core).
"""

from __future__ import annotations

import itertools
import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor, wait
from typing import TypeVar

T = TypeVar("T")

_lock = threading.Lock()
_local = threading.local()
_pool: ThreadPoolExecutor | None = None
_threads = 0


def available_cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on every platform
        return os.cpu_count() or 1


def set_threads(threads: int | None) -> None:
    """Use ``threads`` threads per call (the caller's included); ``None`` = one per available core."""
    global _pool, _threads
    wanted = available_cores() if threads is None else threads
    if wanted < 1:
        raise ValueError(f"threads must be at least 1, got {wanted}")
    with _lock:
        old, _pool, _threads = _pool, None, wanted
    if old is not None:
        old.shutdown(wait=False)


def threads() -> int:
    """Threads a call may use, the caller's included."""
    if _threads == 0:
        set_threads(None)
    return _threads


def _worker_pool() -> ThreadPoolExecutor | None:
    global _pool
    if getattr(_local, "worker", False):
        return None
    count = threads()
    if count == 1:
        return None
    with _lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(max_workers=count - 1, thread_name_prefix="grasp-core", initializer=_mark_worker)
        return _pool


def _mark_worker() -> None:
    _local.worker = True


def run_all(tasks: Sequence[Callable[[], T]]) -> list[T]:
    """Run the tasks, the first on the calling thread and the rest on the pool; their results in order.

    A task the pool has not started by the time the caller is free is taken back and run by the caller, so a busy
    pool (another request's work) never holds a call up. An exception from a task is raised here once no task of
    this call runs any more."""
    pool = _worker_pool()
    if pool is None or len(tasks) < 2:
        return [task() for task in tasks]
    futures: list[Future[T]] = [pool.submit(task) for task in tasks[1:]]
    try:
        first = tasks[0]()
    except BaseException:
        for future in futures:
            future.cancel()
        wait(futures)
        raise
    results = [first]
    error: BaseException | None = None
    for task, future in zip(tasks[1:], futures, strict=True):
        if error is not None:
            future.cancel()
        elif future.cancel():  # not started: run it here
            try:
                results.append(task())
            except BaseException as raised:
                error = raised
        elif future.exception() is not None:
            error = future.exception()
        else:
            results.append(future.result())
    if error is not None:
        wait(futures)
        raise error
    return results


def for_each(function: Callable[[int], None], count: int) -> None:
    """Call ``function(i)`` for i in 0…count−1, items handed out one at a time to whichever thread is free (the
    items may take very different times). ``function`` writes its own outputs; nothing is returned."""
    if count <= 0:
        return
    pool = _worker_pool()
    if pool is None or count == 1:
        for i in range(count):
            function(i)
        return
    counter = itertools.count()  # next() on it is atomic under the GIL

    def drain() -> None:
        while (i := next(counter)) < count:
            function(i)

    run_all([drain] * min(threads(), count))
