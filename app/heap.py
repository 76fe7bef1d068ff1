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
M_ARENA_MAX = -8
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


def malloc_info() -> str | None:
    """glibc's ``malloc_info(0, …)``: its XML description of every arena (``<heap nr="…">`` each), or ``None``
    off glibc."""
    libc = _libc()
    if libc is None or not hasattr(libc, "malloc_info") or not hasattr(libc, "open_memstream"):
        return None
    buffer, size = ctypes.c_char_p(), ctypes.c_size_t()
    libc.open_memstream.restype = ctypes.c_void_p
    stream = libc.open_memstream(ctypes.byref(buffer), ctypes.byref(size))
    libc.malloc_info(0, ctypes.c_void_p(stream))
    libc.fclose(ctypes.c_void_p(stream))
    text = ctypes.string_at(buffer, size.value).decode()
    libc.free(buffer)
    return text


def malloc_trim() -> bool:
    """glibc's ``malloc_trim(0)``: free heap pages back to the kernel; whether the C library has it."""
    libc = _libc()
    function = None if libc is None else getattr(libc, "malloc_trim", None)
    if function is None:
        return False
    function(0)
    return True
