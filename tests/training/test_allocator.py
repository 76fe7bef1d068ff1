from __future__ import annotations

import json
import platform
import subprocess
import sys

import pytest

import app.heap as heap
import app.training.allocator as allocator

ON_GLIBC = sys.platform == "linux" and platform.libc_ver()[0] == "glibc"

# In a child process, so that this test run's own allocator is left as it is: the resident size (MB, from
# /proc/self/statm) before a 200 MB array, with it, and after it is freed.
_RESIDENT_AFTER_FREE = """
import json, sys
import numpy as np
from app.training.allocator import keep_freed_memory

def resident_mb():
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * 4096 / 2**20

took = keep_freed_memory() if sys.argv[1] == "keep" else None
before = resident_mb()
block = np.ones(50_000_000, dtype=np.float32)
held = resident_mb()
del block
print(json.dumps({"took": took, "before": before, "held": held, "after": resident_mb()}))
"""


def _resident(mode: str) -> dict:
    done = subprocess.run(
        [sys.executable, "-c", _RESIDENT_AFTER_FREE, mode], capture_output=True, text=True, check=True
    )
    return json.loads(done.stdout)


@pytest.mark.skipif(not ON_GLIBC, reason="glibc's mallopt: Linux with glibc only")
def test_freed_memory_stays_with_the_process_only_when_kept() -> None:
    kept, plain = _resident("keep"), _resident("plain")
    assert kept["took"] is True
    for run in (kept, plain):
        assert run["held"] - run["before"] > 150  # the array was resident
    assert kept["after"] - kept["before"] > 150  # freed, kept for the next array
    assert plain["after"] - plain["before"] < 50  # freed, handed back to the kernel (glibc's default)


def test_without_mallopt_it_does_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(heap, "_libc", lambda: None)  # a C library without glibc's allocator calls
    assert allocator.keep_freed_memory() is False
    assert heap.malloc_trim() is False
