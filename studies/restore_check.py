"""Whether ``paired_states.SavedState`` restores a cluttered table exactly: what the next capture sees included::

    MUJOCO_GL=egl .venv-sim/bin/python -m studies.restore_check [SEED]

Resets a table of three objects to ``SEED`` (1100 by default, a tuning seed) and captures it. It then saves the
state and executes a top-down grasp at the first object's own pose (``clients.baxter_sim.selfcheck.true_pose``; no
service: the check is of the restore, not of a grasp). It restores the state and captures again. Prints one JSON
line: the grasp's cause, how many pixels of colour differ between the two captures, the largest depth difference
(metres) and the largest difference of the objects' body positions (metres). An exact restore prints zeros. The
paired-state studies' A loop is the plain loop only if it does (``reports/studies/floor_sent/``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # paired_states, beside this script
from paired_states import OBJECTS, SavedState

from clients.baxter_sim.scene import BaxterScene
from clients.baxter_sim.selfcheck import true_pose


def main(seed: int) -> dict[str, object]:
    with BaxterScene(seed, objects_per_scene=OBJECTS) as scene:
        before = scene.capture()
        positions = scene.object_positions().copy()
        saved = SavedState.of(scene)
        pose = true_pose(scene)
        outcome = scene.execute(pose, 0.07)
        saved.restore(scene)
        after = scene.capture()
        return {
            "cause": str(outcome.cause),
            "rgb_pixels_differing": int((before.rgb != after.rgb).any(axis=2).sum()),
            "depth_max_difference_m": float(np.max(np.abs(before.depth_m - after.depth_m))),
            "positions_max_difference_m": float(np.max(np.abs(positions - scene.object_positions()))),
        }


if __name__ == "__main__":
    print(json.dumps(main(int(sys.argv[1]) if len(sys.argv) > 1 else 1100)))
