"""The shipped model's answers with a gripper on Cornell frames, as JSON (for comparing two versions of the code)::

    PYTHONPATH=. .venv/bin/python studies/checks_dump.py dump OUT.json [CORNELL_DIR [FRAMES]]
    PYTHONPATH=. .venv/bin/python studies/checks_dump.py compare BEFORE.json AFTER.json

Per frame (the first FRAMES of CORNELL_DIR, ../shared/data/cornell and 25 by default; kinect_v1 intrinsics as the
dataset has them), ``rethink_electric``, ``top_k`` 5: every answered grasp's rectangle, probabilities and checks
(``repr`` of each float, so equal text is equal bits). ``compare`` prints how many grasps are the same in both, on
every field the first has, and which check fields only the second has.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict
from pathlib import Path

from app.core.detector import GraspDetector
from app.core.gripper import Gripper
from app.datasets.cornell import CornellDataset
from app.store import ModelStore


def main(out: str, cornell: str = "../shared/data/cornell", frames: int = 25) -> None:
    stored = ModelStore("model_store").load("grasp-forest")
    detector = GraspDetector(stored.model)
    gripper = Gripper.preset("rethink_electric")
    dataset = CornellDataset(cornell)
    answers = {}
    for sample_id in dataset.sample_ids[:frames]:
        detection = detector.detect(dataset.load(sample_id).frame, top_k=5, gripper=gripper)
        answers[sample_id] = [
            {
                "rectangle": [repr(float(v)) for v in (g.rectangle.x, g.rectangle.y, g.rectangle.angle)],
                "probability": repr(g.probability),
                "execution_probability": repr(g.execution_probability),
                "checks": {k: repr(v) for k, v in asdict(g.check).items()},
            }
            for g in detection.grasps
        ]
    with open(out, "w") as file:
        json.dump({"model": f"{stored.name} {stored.version}", "answers": answers}, file, indent=1)


def compare(before_path: str, after_path: str) -> None:
    before, after = (json.loads(Path(p).read_text()) for p in (before_path, after_path))
    grasps = same = 0
    new: set[str] = set()
    for sample_id, answered in before["answers"].items():
        for old, now in zip(answered, after["answers"][sample_id], strict=True):
            grasps += 1
            new |= set(now["checks"]) - set(old["checks"])
            same += all(now[k] == old[k] for k in old if k != "checks") and all(
                now["checks"][k] == v for k, v in old["checks"].items()
            )
    models = f"{before['model']} / {after['model']}"
    print(f"{models}: {same} of {grasps} grasps the same bit for bit; new checks {sorted(new)}")


if __name__ == "__main__":
    if sys.argv[1] == "compare":
        compare(sys.argv[2], sys.argv[3])
    else:
        main(sys.argv[2], *sys.argv[3:4], *(int(v) for v in sys.argv[4:]))
