"""A probe (issue #32, ``reports/studies/arm_tracking/``): how near robosuite's OSC holds the simulated Baxter's
grip site to targets across the table, and how near an outer loop feeding back the remaining error brings it::

    MUJOCO_GL=egl PYTHONPATH=. .venv-sim/bin/python studies/arm_tracking_probe.py > OUT.txt

On tuning table 1067's scene (three objects; the targets lie above them), for each target (world metres) and arm:
the target is approached over 30 steps from the park, pointing down; the error is printed after 30 and 300 steps
held there, then after each of five corrections (the command moved by the remaining error, 30 steps apart).
"""

from __future__ import annotations

import numpy as np

from clients.baxter_sim.grasping import nearest_symmetric
from clients.baxter_sim.scene import BaxterScene

SEED = 1067
TARGETS_WORLD = ((-0.05, 0.0, 0.90), (0.06, 0.0, 0.95), (0.10, -0.005, 0.954), (0.12, -0.02, 0.984), (0.20, 0.0, 0.95),
                 (0.0, 0.10, 0.90))  # fmt: skip


def error_cm(scene: BaxterScene, arm: str, target: np.ndarray) -> float:
    return round(float(np.linalg.norm(scene.eef_pose(arm)[0] - target)) * 100, 2)


def main() -> None:
    with BaxterScene(SEED, objects_per_scene=3, arm_tracking="osc") as scene:
        for target_tuple in TARGETS_WORLD:
            target = np.array(target_tuple)
            for arm in ("right", "left"):
                scene.reset(SEED)
                _, current = scene.eef_pose(arm)
                rotation = nearest_symmetric(np.array([1.0, 0.0]), current)
                start, _ = scene.eef_pose(arm)
                for k in range(1, 31):
                    scene.targets[arm] = (start + (target - start) * k / 30, rotation)
                    scene.step()
                scene.hold(30)
                held_30 = error_cm(scene, arm, target)
                scene.hold(270)
                held_300 = error_cm(scene, arm, target)
                command, corrected = target.copy(), []
                for _ in range(5):
                    command = command + (target - scene.eef_pose(arm)[0])
                    scene.targets[arm] = (command, rotation)
                    scene.hold(30)
                    corrected.append(error_cm(scene, arm, target))
                print(f"{arm:5s} target {target_tuple}: OSC error {held_30} cm after 30 steps, {held_300} after 300; "
                      f"corrected every 30 steps: {corrected} cm", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
