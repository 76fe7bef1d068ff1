"""How a slipping grasp loses its object: the object's height and the grip through the lift and the hold.

Run in the simulator's venv, on tuning seeds only::

    MUJOCO_GL=egl PYTHONPATH=. .venv-sim/bin/python studies/lift_trace_probe.py SEED [SEED …]

For each table (three objects, the default client and model, at most four attempts), at every control step from
the lift's start to the end of the hold: the grip site's rise, the rise of the object that ended nearest the grip
site's path (the one aimed at), the finger joints' travel from open (metres) and the summed normal force of each
finger's contacts with any object (newtons, ``mujoco.mj_contactForce``). Prints one line per attempt that reached
the lift, with the checks of the grasp the service answered and its trace at every fifth step, to stdout
(``reports/studies/lift_trace_probe/``).
"""

from __future__ import annotations

import sys

import mujoco
import numpy as np
from tuning_tables import clear_tables, recorded_answers  # studies/tuning_tables.py, the script's own folder

import clients.baxter_sim.grasping as grasping
from clients.baxter_sim.scene import BaxterScene

ATTEMPTS = 4
#: robosuite's Rethink finger joints, open: the left at +this many metres, the right at −this; each closes towards
#: the other side (its control range is the other finger's: ``reports/studies/finger_volume/``).
OPEN_JOINT_M = 0.0115
#: What the probe prints of the answered grasp's checks.
CHECKS = ("width_m", "antipodal_deg", "centre_offset_m", "clearance_m", "edge_margin_m")


def _finger_state(scene: BaxterScene, arm: str) -> tuple[float, float, float, float]:
    """(left finger's travel from open, right's, metres; left finger's summed normal force, right's, newtons)."""
    model, data = scene.env.sim.model._model, scene.env.sim.data._data
    travel = []
    for side, opening_sign in (("l", 1.0), ("r", -1.0)):
        joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"gripper0_{arm}_{side}_finger_joint")
        q = float(data.qpos[model.jnt_qposadr[joint]]) if joint >= 0 else np.nan
        travel.append(OPEN_JOINT_M - opening_sign * q)
    forces = {"l": 0.0, "r": 0.0}
    wrench = np.zeros(6)
    for i in range(data.ncon):
        contact = data.contact[i]
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in (contact.geom1, contact.geom2)]
        fingers = [n for n in names if n.startswith(f"gripper0_{arm}_")]
        others = [n for n in names if not n.startswith("gripper0_")]
        if len(fingers) != 1 or len(others) != 1 or others[0].startswith("table"):
            continue
        mujoco.mj_contactForce(model, data, i, wrench)
        side = "l" if f"gripper0_{arm}_l_" in fingers[0] else "r" if f"gripper0_{arm}_r_" in fingers[0] else None
        if side:
            forces[side] += float(wrench[0])
    return travel[0], travel[1], forces["l"], forces["r"]


def main(seeds: list[int]) -> None:
    move, grasp_from_above, step = grasping._move, grasping._grasp_from_above, BaxterScene.step
    answers = recorded_answers()

    trace: list[tuple[float, ...]] = []
    state: dict[str, object] = {"arm": None, "start": None}

    def recording_step(scene: BaxterScene) -> None:
        step(scene)
        arm = state["arm"]
        if arm is not None:
            site = scene.eef_pose(arm)[0]
            heights = [float(scene.env.sim.data.body_xpos[b][2]) for b in scene.object_body_ids]
            trace.append((float(site[2]), *heights, *_finger_state(scene, arm)))

    def watched_move(scene, arm, position, rotation, steps, settle, watch=None):
        if steps == grasping.LIFT_STEPS and watch is None and settle == 10:  # the lift, after the close
            state["arm"] = arm
            trace.clear()
            site = scene.eef_pose(arm)[0]
            trace.append((float(site[2]), *[float(scene.env.sim.data.body_xpos[b][2]) for b in scene.object_body_ids],
                          *_finger_state(scene, arm)))  # fmt: skip
        return move(scene, arm, position, rotation, steps, settle, watch)

    def watched_grasp(scene, arm, position, rotation, before):
        outcome = grasp_from_above(scene, arm, position, rotation, before)
        state["arm"] = None
        if trace:
            rows = np.array(trace)
            site_rise = rows[:, 0] - rows[0, 0]
            k = outcome.judged if isinstance(outcome.judged, int) else 0
            rise = rows[:, 1 + k] - rows[0, 1 + k]
            n = len(scene.object_body_ids)
            tl, tr, fl, fr = (rows[:, 1 + n + j] for j in range(4))
            peak = int(np.argmax(rise))
            best = answers[-1] if answers else None
            checks = dict(best.checks or {}) if best is not None else {}
            said = ", ".join(f"{name} {checks[name]:.3g}" for name in CHECKS if checks.get(name) is not None)
            stage = None if best is None else best.execution_probability
            print(f"  answered: probability {best.probability if best else float('nan'):.3f}, execution "
                  f"{float('nan') if stage is None else stage:.3f}; {said}")  # fmt: skip
            print(f"  {outcome.cause}: travel l/r {tl[0] * 100:.2f}/{tr[0] * 100:.2f} cm, force l/r {fl[0]:.1f}/"
                  f"{fr[0]:.1f} N at the lift's start; object's peak rise {rise[peak] * 100:.1f} cm at step {peak} "
                  f"(grip {site_rise[peak] * 100:.1f} cm), {rise[-1] * 100:.1f} cm at the end", flush=True)  # fmt: skip
            for i in range(0, len(rows), 5):
                print(f"    step {i:2d}: grip +{site_rise[i] * 100:5.1f} cm, object +{rise[i] * 100:5.1f} cm, travel "
                      f"{tl[i] * 100:.2f}/{tr[i] * 100:.2f} cm, force {fl[i]:5.1f}/{fr[i]:5.1f} N")  # fmt: skip
        trace.clear()
        return outcome

    grasping._move, grasping._grasp_from_above, BaxterScene.step = watched_move, watched_grasp, recording_step
    clear_tables(seeds, ATTEMPTS)


if __name__ == "__main__":
    main([int(seed) for seed in sys.argv[1:]])
