"""Keep the memory a training process frees, so that its next large arrays reuse it (glibc only).

glibc serves every block above its mmap threshold (at most 32 MB) with a fresh ``mmap`` and hands it back to the
kernel when it is freed. A training run makes and drops many arrays of hundreds of megabytes (each round's stacked
rows, each ranking fold's subset of them, the forests' copies of the selected columns), so it keeps asking the
kernel for new pages, and every first touch of a page costs a fault, in kernel time (on the development machine,
a virtual machine, a page faulted in afresh cost several times what a reused one did). With
:func:`keep_freed_memory` blocks come from the heap, and freed ones stay there for the next array: the process's
resident size stays near its peak until it ends, which a training job does anyway. The arrays, and so the model,
are the same; only where their bytes live changes. The time it saves is measured in ``reports/bench_runs/``
(``train_alloc_*``). Elsewhere (musl, macOS) it does nothing.
"""

from __future__ import annotations

from app.heap import M_MMAP_MAX, M_TRIM_THRESHOLD, MALLOPT_MAX, mallopt


def keep_freed_memory() -> bool:
    """Serve large blocks from the heap and keep freed ones there for the rest of the process (up to
    :data:`app.heap.MALLOPT_MAX` bytes at the heap's top); whether it took effect (``False`` off glibc)."""
    return mallopt(M_MMAP_MAX, 0) and mallopt(M_TRIM_THRESHOLD, MALLOPT_MAX)
