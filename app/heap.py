"""The C library's allocator settings (glibc's ``mallopt`` and ``malloc_trim``), for the service and training alike.

Who sets what, and why, is with the callers: the service keeps a request's freed arrays for the next request and
trims when idle (:mod:`app.api.memory`); a training process keeps every freed block (:mod:`app.training.allocator`).
Off glibc (macOS, musl) these functions do nothing and say so.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from functools import cache

# glibc's <malloc.h> parameter numbers for mallopt.
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
M_MMAP_MAX = -4
#: The largest value mallopt takes (a C int).
MALLOPT_MAX = 2**31 - 1


@cache
def _libc() -> ctypes.CDLL | None:
    name = ctypes.util.find_library("c")
    try:
        return ctypes.CDLL(name) if name else None
    except OSError:
        return None


def mallopt(parameter: int, value: int) -> bool:
    """glibc's ``mallopt(parameter, value)``; whether the C library has it and took the value."""
    libc = _libc()
    function = None if libc is None else getattr(libc, "mallopt", None)
    if function is None:
        return False
    return bool(function(ctypes.c_int(parameter), ctypes.c_int(value)))


def malloc_trim() -> bool:
    """glibc's ``malloc_trim(0)``: free heap pages back to the kernel; whether the C library has it."""
    libc = _libc()
    function = None if libc is None else getattr(libc, "malloc_trim", None)
    if function is None:
        return False
    function(0)
    return True
