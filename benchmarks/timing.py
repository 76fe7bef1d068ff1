"""Timing helpers shared by the benchmarks: medians over repeated runs, and a short cProfile summary."""

from __future__ import annotations

import argparse
import cProfile
import json
import platform
import pstats
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_info

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def time_ms(run: Callable[[], Any], repeats: int = 30, warmup: int = 3) -> dict[str, float | int]:
    """Median, 10th and 90th percentile wall time of ``run()`` in milliseconds over ``repeats`` runs."""
    for _ in range(warmup):
        run()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        samples.append((time.perf_counter() - start) * 1e3)
    p10, p50, p90 = np.percentile(samples, [10, 50, 90])
    return {
        "median_ms": round(float(p50), 3),
        "p10_ms": round(float(p10), 3),
        "p90_ms": round(float(p90), 3),
        "runs": repeats,
    }


def top_functions(run: Callable[[], Any], repeats: int = 10, limit: int = 8) -> list[dict[str, float | str]]:
    """The functions with the most own time while running ``run()`` ``repeats`` times (cProfile)."""
    profiler = cProfile.Profile()
    profiler.enable()
    for _ in range(repeats):
        run()
    profiler.disable()
    stats = pstats.Stats(profiler)
    rows = []
    for (filename, line, name), (_, _, own, cumulative, _) in stats.stats.items():  # type: ignore[attr-defined]
        rows.append((own, cumulative, f"{Path(filename).name}:{line}({name})"))
    rows.sort(reverse=True)
    return [
        {
            "function": where,
            "own_ms_per_run": round(own / repeats * 1e3, 3),
            "cumulative_ms_per_run": round(cum / repeats * 1e3, 3),
        }
        for own, cum, where in rows[:limit]
    ]


def speed_reference() -> dict[str, float]:
    """Two fixed workloads timed the same way, so that runs on a busier or slower machine can be told apart (this
    shared 2-core machine has been seen to run the same code 2–2.5× slower from one hour to the next):
    ``numpy_ms`` is memory-bound (element-wise passes over 2 × 32 MB arrays), ``python_ms`` interpreter-bound."""
    a, b = np.ones(4_000_000), np.ones(4_000_000)

    def numpy_passes() -> None:
        for _ in range(10):
            np.add(a, b, out=a)

    def python_loop() -> None:
        sum(range(1_000_000))

    return {
        "numpy_ms": time_ms(numpy_passes, repeats=15)["median_ms"],
        "python_ms": time_ms(python_loop, repeats=15)["median_ms"],
        "two_threads_ratio": two_threads_ratio(),
    }


def two_threads_ratio() -> float:
    """Wall time of a cache-resident compute workload run on two threads at once ÷ the same run on one: ~1 when
    both cores are free, ~2 when only one is (detection spreads its work over both, :mod:`app.core.parallel`)."""
    x = np.linspace(0.0, 1.0, 32_768)

    def work() -> None:
        for _ in range(40):
            np.sin(x)  # releases the GIL

    alone = time_ms(work, repeats=15)["median_ms"]
    with ThreadPoolExecutor(max_workers=1) as pool:

        def together() -> None:
            other = pool.submit(work)
            work()
            other.result()

        both = time_ms(together, repeats=15)["median_ms"]
    return round(both / alone, 2)


def cpu_model() -> str:
    """The processor's name as Linux reports it (``/proc/cpuinfo``), or the platform's where there is none."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def machine() -> dict[str, Any]:
    """Where the numbers were measured, with :func:`speed_reference` timings taken now."""
    import os

    return {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpu_model": cpu_model(),
        # The BLAS kernels chosen for this CPU: another family sums in another order, and the trained models (the
        # scorer's last bits, then the search's candidates) differ with it.
        "blas": [
            {key: pool.get(key) for key in ("internal_api", "version", "architecture", "num_threads")}
            for pool in threadpool_info()
            if pool.get("user_api") == "blas"
        ],
        "cpus": os.cpu_count() or 0,
        # Other work on the machine while this ran (1, 5, 15 minutes): numbers taken beside it are slower.
        "load_average": [round(x, 2) for x in os.getloadavg()],
        "speed_reference": speed_reference(),
    }


def write_report(report: dict[str, Any], out: Path) -> dict[str, Any]:
    """Write ``report`` as indented JSON to ``out`` (its folder made as needed); return it."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n")
    return report


def benchmark_parser(doc: str, out: str) -> argparse.ArgumentParser:
    """A benchmark's command line: described by its docstring's first line, with ``--store`` (the model store it
    serves) and ``--out`` (its report, default ``out``)."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--store", type=Path, default=Path("model_store"))
    parser.add_argument("--out", type=Path, default=Path(out))
    return parser
