"""Exploration: which objects the cached fold models' best grasps miss, over several caches' outcomes.

    .venv/bin/python reports/studies/refine/misses_by_object.py OUTCOMES_JSON [OUTCOMES_JSON ...]

Each file is one cache's per-image outcomes (``refine/outcomes/``). Counts, per object (Cornell's ``objects.csv``;
a Jacquard view's object is its folder), the held-out images whose best grasp was wrong, over all the files; a
robot's trial frames are left out. Prints one line per object with a miss, most missed first.
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

from folders import dataset_folders  # this folder's, on sys.path as the script's own

from app.training.samples import load_samples


def main(paths: list[Path]) -> None:
    objects = {s.sample_id: s.object_id or s.sample_id for s in load_samples(dataset_folders()[:3])}
    missed: Counter[str] = Counter()
    seen: Counter[str] = Counter()
    for path in paths:
        for row in json.loads(path.read_text()):
            if row["sample_id"] not in objects:
                continue
            name = objects[row["sample_id"]]
            seen[name] += 1
            missed[name] += not row["correct"]
    for name in sorted(seen, key=lambda n: (-missed[n] / seen[n], n)):
        if missed[name]:
            print(f"{name:36s} {missed[name]:3d} of {seen[name]:3d} held-out best grasps wrong")
    print(f"in all: {sum(missed.values())} of {sum(seen.values())} wrong, over {len(paths)} files")


if __name__ == "__main__":
    main([Path(p) for p in sys.argv[1:]])
