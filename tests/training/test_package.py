"""The training package's process settings: OpenBLAS's thread timeout, set before numpy loads."""

from __future__ import annotations

import os
import subprocess
import sys

from app.training import OPENBLAS_THREAD_TIMEOUT

_IMPORT_AND_REPORT = """
import os, sys
import app.training
print(os.environ.get("OPENBLAS_THREAD_TIMEOUT"), "numpy" in sys.modules)
"""


def _child(env_value: str | None) -> list[str]:
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_THREAD_TIMEOUT"}
    if env_value is not None:
        env["OPENBLAS_THREAD_TIMEOUT"] = env_value
    done = subprocess.run(
        [sys.executable, "-c", _IMPORT_AND_REPORT], capture_output=True, text=True, check=True, env=env
    )
    return done.stdout.split()


def test_the_package_sets_the_timeout_before_numpy_loads() -> None:
    """``python -m app.training…`` imports ``app`` and ``app.training`` first: neither may load numpy, or
    OpenBLAS would have read its timeout already."""
    assert _child(None) == [OPENBLAS_THREAD_TIMEOUT, "False"]


def test_a_timeout_from_the_environment_is_kept() -> None:
    assert _child("12") == ["12", "False"]
