"""Why lifted grasps slip on cluttered tables: at the end of the close, what holds the object and how hard.

Run in the simulator's venv, on tuning seeds only::

    MUJOCO_GL=egl PYTHONPATH=. .venv-sim/bin/python studies/slip_probe.py SEED [SEED …]

For each table (three objects, the default client and model, at most four attempts), just before the lift: the
finger joints' positions (metres; robosuite's Rethink fingers travel ±0.0115), and each contact of a gripper geom
with an object, with its normal force (newtons, ``mujoco.mj_contactForce``) and its height above the fingertip
site; then the attempt's outcome. Prints to stdout (``reports/studies/slip_probe/``).
"""

from __future__ import annotations

import sys

import mujoco
import numpy as np
from tuning_tables import tuning_tables  # studies/tuning_tables.py, the script's own folder

import clients.baxter_sim.clutter as clutter
import clients.baxter_sim.grasping as grasping
from clients.baxter_sim.scene import BaxterScene
from clients.robot_client import PollPolicy

ATTEMPTS = 4


def _report_grip(scene: BaxterScene, arm: str) -> dict[str, float]:
    model, data = scene.env.sim.model._model, scene.env.sim.data._data
    fingers = [
        j for j in range(model.njnt) if "finger_joint" in (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or "")
    ]
    joints = {
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j): round(float(data.qpos[model.jnt_qposadr[j]]), 4)
        for j in fingers
    }
    print(f"    before the lift ({arm} arm): finger joints {joints}")
    force = np.zeros(6)
    totals = {"left_finger_n": 0.0, "right_finger_n": 0.0}
    tip_z = scene.eef_pose(arm)[0][2] - grasping.TIP_BEYOND_SITE_M
    for i in range(data.ncon):
        contact = data.contact[i]
        a = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, contact.geom1) or str(contact.geom1)
        b = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, contact.geom2) or str(contact.geom2)
        if ("gripper" in a) == ("gripper" in b):
            continue
        mujoco.mj_contactForce(model, data, i, force)
        gripper_geom = a if "gripper" in a else b
        if f"gripper0_{arm}_l_" in gripper_geom:
            totals["left_finger_n"] += float(force[0])
        elif f"gripper0_{arm}_r_" in gripper_geom:
            totals["right_finger_n"] += float(force[0])
        print(f"      {a} | {b}: normal {force[0]:.1f} N, {100 * (contact.pos[2] - tip_z):.1f} cm above the tips")
    return totals


def main(seeds: list[int]) -> None:
    move = grasping._move
    grips: list[dict[str, float]] = []
    by_outcome: dict[str, list[float]] = {}

    def watched_move(scene, arm, position, rotation, steps, settle, watch=None):
        if steps == grasping.LIFT_STEPS and watch is None and settle == 10:  # the lift, after the close
            grips.append(_report_grip(scene, arm))
        return move(scene, arm, position, rotation, steps, settle, watch)

    grasping._move = watched_move
    with tuning_tables(seeds) as (client, scene):
        for seed in seeds:
            print(f"table {seed}", flush=True)
            grips.clear()
            table = clutter.clear_table(scene, client, seed, PollPolicy(), max_attempts=ATTEMPTS)
            print(f"  objects {[spec.kind for spec in scene.object_specs]}")
            closed = iter(grips)  # one grip per attempt that reached the lift, in order
            for attempt in table.attempts:
                detail = attempt.outcome.get("detail") if attempt.outcome else None
                grip = next(closed) if attempt.cause in ("success", "slip", "miss") else None
                weaker = min(grip.values()) if grip else None
                if weaker is not None:
                    by_outcome.setdefault(attempt.cause, []).append(weaker)
                print(f"  attempt {attempt.number}: {attempt.kind} {attempt.cause} ({detail}); weaker finger "
                      f"{'—' if weaker is None else f'{weaker:.1f} N'}", flush=True)  # fmt: skip
    print("the weaker finger's normal force before the lift (N), by outcome:")
    for cause, forces in sorted(by_outcome.items()):
        bands = [sum(lo <= f < hi for f in forces) for lo, hi in ((0, 5), (5, 10), (10, 15), (15, 20), (20, 1e9))]
        print(f"  {cause}: {len(forces)} attempts, median {np.median(forces):.1f}; <5 / 5–10 / 10–15 / 15–20 / ≥20 N: "
              f"{' / '.join(map(str, bands))}")  # fmt: skip


if __name__ == "__main__":
    main([int(seed) for seed in sys.argv[1:]])
