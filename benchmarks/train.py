"""Training benchmark: the default model's training job, timed from the command line (writes reports/bench_train.json).

Run with ``make bench`` or ``python -m benchmarks.train [--config FILE]``. Runs ``python -m app.training`` on every
dataset folder present under ``../shared/data`` (Cornell, Jacquard, Jacquard-more; the default model's data) with
``--no-cv`` (plus any ``--extra-dataset``, e.g. the simulated trials the shipped model also learnt from), into a
temporary store, in a child process: the wall time from start to the published version (what
the job prints) and the whole command's, the child's peak resident memory, and the published model's fingerprint (so
two runs show whether they made the same model). Skipped (no file written) without
``../shared/data``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from app.training import OPENBLAS_THREAD_TIMEOUT
from benchmarks.timing import SHARED_DATA, machine

DATASETS = ("cornell", "jacquard", "jacquard-more")


def run(config: Path | None, out: Path, extra: list[Path] | None = None) -> dict | None:
    folders = [SHARED_DATA / name for name in DATASETS if (SHARED_DATA / name).is_dir()]
    if not folders:
        print(f"skipped: no dataset under {SHARED_DATA}")
        return None
    folders += extra or []
    with tempfile.TemporaryDirectory() as store:
        argv = [sys.executable, "-m", "app.training", "--store", store, "--no-cv", "--quiet"]
        for folder in folders:
            argv += ["--dataset", str(folder)]
        if config is not None:
            argv += ["--config", str(config)]
        start = time.perf_counter()
        done = subprocess.run(argv, capture_output=True, text=True, check=True)
        command_s = time.perf_counter() - start
        published = sorted(Path(store).glob("*/v*/metadata.json"))
        fingerprint = json.loads(published[-1].read_text()).get("model_fingerprint") if published else None
    child = resource.getrusage(resource.RUSAGE_CHILDREN)  # the one training child this process waited for
    printed = re.search(r"([0-9.]+) s from reading the files to the published version", done.stdout)
    report = {
        "datasets": [str(f) for f in folders],
        "config": None if config is None else str(config),
        "config_text": None if config is None else config.read_text(),  # a temporary file's settings stay on record
        "machine": machine(),
        "train_to_published_s": float(printed.group(1)) if printed else None,
        "command_s": round(command_s, 1),
        "peak_rss_mb": round(child.ru_maxrss / 1024, 1),
        # Where the hour's speed goes: the kernel's share of the child's time, most of it first touches of pages.
        "system_s": round(child.ru_stime, 1),
        "user_s": round(child.ru_utime, 1),
        "minor_page_faults": child.ru_minflt,
        # What the child's OpenBLAS threads spin for (2^n cycles): the environment's, else app.training's.
        "openblas_thread_timeout": os.environ.get("OPENBLAS_THREAD_TIMEOUT", OPENBLAS_THREAD_TIMEOUT),
        "job_output": done.stdout.strip().splitlines()[-1],
        "model_fingerprint": fingerprint,  # equal for equal models (GraspModel.fingerprint)
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n")
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path)
    parser.add_argument("--out", type=Path, default=Path("reports/bench_train.json"))
    parser.add_argument("--extra-dataset", type=Path, action="append", default=[], help="another folder (repeatable)")
    args = parser.parse_args(argv)
    report = run(args.config, args.out, args.extra_dataset)
    if report is not None:
        print(
            f"training: {report['train_to_published_s']} s to the published version, {report['command_s']} s "
            f"for the command, peak RSS {report['peak_rss_mb']} MB; wrote {args.out}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
