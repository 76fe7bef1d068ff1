"""Why descents stall on cluttered tables: each attempt's service checks, and at a stall what the fingers touch.

Run in the simulator's venv, on tuning seeds only::

    MUJOCO_GL=egl PYTHONPATH=. .venv-sim/bin/python studies/stall_probe.py SEED [SEED …]

For each table (three objects, the default client, at most four attempts): the best grasp's ``checks`` and pose as
the service answered them, and, where the descent stopped more than the reach tolerance short, the grip site's
target and where it stopped, and the contacts of the gripper's geoms then (which finger geom rests on which
object, world metres). Prints to stdout (``reports/studies/finger_volume/stall_probe.txt``).
"""

from __future__ import annotations

import json
import sys

import numpy as np
from tuning_tables import tuning_tables  # studies/tuning_tables.py, the script's own folder

import clients.baxter_sim.clutter as clutter
import clients.baxter_sim.grasping as grasping
from clients.baxter_sim.scene import BaxterScene
from clients.robot_client import PollPolicy

ATTEMPTS = 4


def _gripper_contacts(scene: BaxterScene) -> list[tuple[str, str, list[float]]]:
    model, data = scene.env.sim.model, scene.env.sim.data
    found = []
    for contact in data.contact[: data.ncon]:
        a = model.geom_id2name(contact.geom1) or str(contact.geom1)
        b = model.geom_id2name(contact.geom2) or str(contact.geom2)
        if "gripper" in a or "gripper" in b:
            found.append((a, b, np.round(contact.pos, 3).tolist()))
    return found


def main(seeds: list[int]) -> None:
    move = grasping._move

    def watched_move(scene, arm, position, rotation, steps, settle, watch=None):
        error = move(scene, arm, position, rotation, steps, settle, watch)
        if error > grasping.REACH_TOLERANCE_M and watch is not None:  # the descent (only it watches)
            stopped = np.round(scene.eef_pose(arm)[0], 3).tolist()
            print(f"    stalled {error * 100:.1f} cm short: target {np.round(position, 3).tolist()}, at {stopped}")
            for touching in _gripper_contacts(scene)[:6]:
                print(f"      contact {touching}")
        return error

    select = clutter.select

    def shown_select(capture, result, selection):
        chosen = select(capture, result, selection)
        best = result.raw["best"]
        print(f"  attempt: probability {best['probability']:.3f}, execution {best.get('execution_probability')}")
        print(f"    checks {json.dumps(best.get('checks'))}")
        pose, axis = np.round(chosen.position_m, 3).tolist(), np.round(chosen.closing_axis, 3).tolist()
        print(f"    pose (base) {pose}, axis {axis}")
        return chosen

    grasping._move, clutter.select = watched_move, shown_select
    with tuning_tables(seeds) as (client, scene):
        for seed in seeds:
            print(f"table {seed}")
            table = clutter.clear_table(scene, client, seed, PollPolicy(), max_attempts=ATTEMPTS)
            print(f"  objects {[spec.kind for spec in scene.object_specs]}")
            for attempt in table.attempts:
                detail = attempt.outcome.get("detail") if attempt.outcome else None
                print(f"  attempt {attempt.number}: {attempt.kind} {attempt.cause} ({detail})")


if __name__ == "__main__":
    main([int(seed) for seed in sys.argv[1:]])
