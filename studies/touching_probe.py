"""How well ``separate_touching`` (``app/core/touching.py``) parts a cluttered table into its objects, against the
simulator's own body-id render: the probe its defaults were chosen on (issue #32, ``reports/studies/clutter_retry/``).

    .venv-sim/bin/python studies/touching_probe.py capture DIR SEED …   # the sim's venv: frames and body ids
    PYTHONPATH=. .venv/bin/python studies/touching_probe.py score DIR   # the service's venv: the table of settings

``capture`` resets the simulated Baxter's table of three objects to each seed and saves the head camera's frame, the
body id of every pixel and the objects' body ids (``DIR/table_SEED.npz``). ``score`` finds the foreground as the
service does and splits it with each setting of a small grid. A table **parts** when the pieces are as many as its
visible objects (those with at least 300 pixels in the foreground), each piece's pixels are mostly (≥ 70 %) one
object, and no two pieces are mostly the same one. The output goes to stdout:
``reports/studies/clutter_retry/touching_probe.txt``.
"""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np

VISIBLE_PX = 300
PURITY = 0.7


def capture(folder: Path, seeds: list[int]) -> None:
    from clients.baxter_sim.scene import BaxterScene

    folder.mkdir(parents=True, exist_ok=True)
    with BaxterScene(seeds[0], objects_per_scene=3) as scene:
        for seed in seeds:
            scene.reset(seed)
            rgb, depth, intrinsics, _ = scene.capture()
            bodies = np.asarray(scene.object_body_ids)
            np.savez_compressed(
                folder / f"table_{seed}.npz", rgb=rgb, depth=depth, k=np.asarray(intrinsics), seg=scene.segmentation(),
                bodies=bodies,
            )  # fmt: skip
            print(seed, "objects", bodies.tolist(), flush=True)


def parts(foreground, seg: np.ndarray, bodies: np.ndarray, visible: int) -> bool:
    """Whether the pieces of ``foreground`` are the table's visible objects (see the module docstring)."""
    majority = []
    for label in range(1, foreground.n_objects + 1):
        ids, counts = np.unique(seg[foreground.object_mask(label)], return_counts=True)
        if counts.max() / counts.sum() < PURITY or ids[np.argmax(counts)] not in bodies:
            return False
        majority.append(int(ids[np.argmax(counts)]))
    return foreground.n_objects == visible and len(set(majority)) == len(majority)


def score(folder: Path) -> None:
    from app.core.foreground import find_foreground
    from app.core.rgbd import CameraIntrinsics, RGBDFrame
    from app.core.touching import TouchingConfig, separate_touching

    tables = []
    for path in sorted(folder.glob("table_*.npz")):
        data = np.load(path)
        frame = RGBDFrame(rgb=data["rgb"], depth_m=data["depth"].astype(np.float32),
                          intrinsics=CameraIntrinsics(*data["k"]))  # fmt: skip
        joined = find_foreground(frame)
        visible = sum(int(((data["seg"] == b) & joined.mask).sum() >= VISIBLE_PX) for b in data["bodies"])
        tables.append((path.stem, frame, joined, data["seg"], data["bodies"], visible))
    print(f"{len(tables)} tables; objects the foreground alone finds / visible objects:",
          " ".join(f"{t[2].n_objects}/{t[5]}" for t in tables))  # fmt: skip
    default = TouchingConfig()
    print("jump_fraction crease_deg min_share  tables parted  pieces / visible objects, per table")
    for jump, crease, share in itertools.product((0.004, 0.006, 0.01), (40.0, 50.0, 60.0), (0.1, 0.2)):
        config = TouchingConfig(jump_fraction=jump, crease_deg=crease, min_share=share)
        split = [separate_touching(t[2], t[1], config) for t in tables]
        parted = sum(parts(f, t[3], t[4], t[5]) for f, t in zip(split, tables, strict=True))
        mark = "  (the default)" if config == default else ""
        counts = " ".join(f"{f.n_objects}/{t[5]}" for f, t in zip(split, tables, strict=True))
        print(f"{jump:13.3f} {crease:10.0f} {share:9.1f}  {parted:2d} of {len(tables)}      {counts}{mark}")


if __name__ == "__main__":
    if sys.argv[1] == "capture":
        capture(Path(sys.argv[2]), [int(s) for s in sys.argv[3:]])
    elif sys.argv[1] == "score":
        score(Path(sys.argv[2]))
    else:
        raise SystemExit(f"unknown mode {sys.argv[1]!r}: capture or score")
