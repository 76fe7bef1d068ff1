"""Keep the memory a training process frees, so that its next large arrays reuse it (glibc only).

glibc serves every block above its mmap threshold (at most 32 MB) with a fresh ``mmap`` and hands it back to the
kernel when it is freed. A training run makes and drops many arrays of hundreds of megabytes (each round's stacked
rows, each ranking fold's subset of them, the forests' copies of the selected columns), so it keeps asking the
kernel for new pages, and every first touch of a page costs a fault; on a virtual machine, whose host backs a
guest page only when it is first touched after being handed back, that fault is several times dearer. With
:func:`keep_freed_memory` blocks come from the heap, and freed ones stay there for the next array: the process's
resident size stays near its peak until it ends, which a training job does anyway. The arrays, and so the model,
are the same; only where their bytes live changes. The time it saves is measured in ``reports/bench_runs/``
(``train_alloc_*``). Elsewhere (musl, macOS) it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging

logger = logging.getLogger(__name__)

# glibc's <malloc.h>.
_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
#: Freed memory at the top of the heap stays with the process below this many bytes (glibc's limit: a C int).
KEEP_BYTES = 2**31 - 1


def keep_freed_memory() -> bool:
    """Serve large blocks from the heap and keep freed ones there for the rest of the process; whether it took
    effect (``False`` off glibc)."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):
        logger.debug("no mallopt in the C library (%s): the allocator is left as it is", name)
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    # mallopt returns 1 on success and 0 on a refused setting.
    return bool(mallopt(_M_MMAP_MAX, 0)) and bool(mallopt(_M_TRIM_THRESHOLD, KEEP_BYTES))
