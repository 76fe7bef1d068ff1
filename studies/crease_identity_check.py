"""Whether ``app.core.touching.concave_creases`` finds the same creases as its version before its products were
written out by hand (``reports/studies/piece_centres/``), on every Cornell frame, over the whole frame::

    PYTHONPATH=. .venv/bin/python studies/crease_identity_check.py [--before COMMIT] [--cornell DIR]

The earlier version is read from git (``git show COMMIT:app/core/touching.py``) into a module of its own.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from app.core import touching
from app.datasets.cornell import CornellDataset

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--before", default="83e0f63", help="a commit with the earlier concave_creases")
    parser.add_argument("--cornell", type=Path, default=ROOT.parent / "shared" / "data" / "cornell")
    args = parser.parse_args(argv)
    source = subprocess.run(["git", "show", f"{args.before}:app/core/touching.py"], cwd=ROOT, check=True,
                            capture_output=True, text=True).stdout  # fmt: skip
    with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as handle:
        handle.write(source)
    spec = importlib.util.spec_from_file_location("touching_before", handle.name)
    assert spec is not None and spec.loader is not None
    before = importlib.util.module_from_spec(spec)
    sys.modules["touching_before"] = before
    spec.loader.exec_module(before)
    dataset = CornellDataset(args.cornell)
    same = frames = 0
    seconds = {"before": 0.0, "now": 0.0}
    for sample_id in dataset.sample_ids:
        frame = dataset.load(sample_id).frame
        if frame.intrinsics is None or frame.depth_m is None:
            continue
        points = frame.point_cloud_window(0, 0, frame.shape[1], frame.shape[0]).astype(np.float64)
        found = {}
        for name, module in (("before", before), ("now", touching)):
            start = time.perf_counter()
            found[name] = module.concave_creases(points, touching.TouchingConfig().crease_deg)
            seconds[name] += time.perf_counter() - start
        frames += 1
        same += bool(np.array_equal(found["before"], found["now"]))
    print(f"{same} of {frames} Cornell frames: the same creases ({args.before} against now)")
    print(
        f"per whole frame: {seconds['before'] / frames * 1e3:.1f} ms before, {seconds['now'] / frames * 1e3:.1f} ms now"
    )
    return 0 if same == frames else 1


if __name__ == "__main__":
    raise SystemExit(main())
