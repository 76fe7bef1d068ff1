"""On every Cornell frame, whether a switch of the service leaves the shipped model no executable grasp::

    PYTHONPATH=. .venv/bin/python studies/cornell_all_vetoed.py SETTING [CORNELL_DIR]

``SETTING`` is a boolean field of :class:`app.config.Settings` (e.g. ``across_offset_veto``). Each frame is posted
in-process (FastAPI's TestClient, the shipped ``model_store``) as a Cornell user with Baxter's gripper would:
``depth_kind=range``, ``intrinsics=kinect_v1``, ``gripper=rethink_electric``, ``top_k`` 1. The setting is off, then
on. Prints the frames whose answer had every candidate vetoed each way (its best grasp vetoed: the service answers
a vetoed best only then), those answered from objects split where they touch (``touching_split``, e.g. with
``split_when_all_vetoed``), and how many best grasps are the same.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app

DATA = {"depth_kind": "range", "intrinsics": "kinect_v1", "gripper": "rethink_electric", "top_k": "1"}


def answers(root: Path, setting: str, on: bool) -> dict[str, tuple]:
    """Per frame: (every candidate vetoed, the answer's touching_split, the best's x, y and angle, rounded)."""
    settings = Settings(model_store_dir=Path("model_store"), log_level="WARNING", **{setting: on})
    found = {}
    with TestClient(create_app(settings)) as client:
        for rgb in sorted(root.glob("pcd*r.png")):
            sample = rgb.name[:7]
            files = {"rgb": rgb.read_bytes(), "depth": (root / f"{sample}d.tiff").read_bytes()}
            body = client.post("/grasp", files=files, data=DATA).json()
            best = body["best"]
            vetoed = best["checks"]["vetoed"] is not None
            found[sample] = (vetoed, body["touching_split"], *(round(best[k], 3) for k in ("x", "y", "angle_rad")))
    return found


def main(setting: str, root: str = "../shared/data/cornell") -> None:
    logging.disable(logging.INFO)
    off, on = answers(Path(root), setting, False), answers(Path(root), setting, True)
    for name, run in ((f"{setting} off", off), (f"{setting} on", on)):
        vetoed = [sample for sample, answer in run.items() if answer[0]]
        print(f"{name}: every candidate vetoed on {len(vetoed)} of {len(run)} frames: {' '.join(vetoed)}")
        split = [sample for sample, answer in run.items() if answer[1] in ("fallback", "requested")]
        if split:
            print(f"{name}: answered from split objects on {len(split)} frames: {' '.join(split)}")
    same = sum(off[sample][2:] == on[sample][2:] for sample in off)
    print(f"the best grasp the same both ways on {same} of {len(off)} frames")


if __name__ == "__main__":
    main(*sys.argv[1:])
