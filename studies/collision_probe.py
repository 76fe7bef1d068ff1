"""What part of the robot first touches a neighbour, on the attempts that knock one over.

Run in the simulator's venv, on tuning seeds only::

    MUJOCO_GL=egl PYTHONPATH=. .venv-sim/bin/python studies/collision_probe.py SEED [SEED …]

For each table (three objects, the default client and model, at most four attempts), at every control step of an
attempt: every contact between a robot geom (the gripper's or the arm's) and an object. Prints one line per
attempt: its outcome and the checks of the grasp the service answered, the object aimed at, and, for each object
the robot touched, the first robot geom to touch it, how high the lower grip site then was above the object's
centre before the attempt (centimetres, world z), and the robot geoms that touched it at all, to stdout
(``reports/studies/collision_probe/``).
"""

from __future__ import annotations

import sys

import mujoco
from tuning_tables import clear_tables, recorded_answers  # studies/tuning_tables.py, the script's own folder

from clients.baxter_sim.scene import BaxterScene

ATTEMPTS = 4
#: What the probe prints of the answered grasp's checks.
CHECKS = ("width_m", "antipodal_deg", "clearance_m", "finger_volume_clearance_m", "unseen_share")


def _object_of_body(scene: BaxterScene) -> dict[int, int]:
    """Each body id of an object's tree -> the object's index."""
    model = scene.env.sim.model._model
    roots = {int(body): k for k, body in enumerate(scene.object_body_ids)}
    return {b: roots[int(model.body_rootid[b])] for b in range(model.nbody) if int(model.body_rootid[b]) in roots}


def main(seeds: list[int]) -> None:
    step, execute = BaxterScene.step, BaxterScene.execute
    answers = recorded_answers()
    touches: dict[int, list[tuple[str, float]]] = {}
    state: dict[str, object] = {"bodies": {}}

    def recording_step(scene: BaxterScene) -> None:
        step(scene)
        model, data = scene.env.sim.model._model, scene.env.sim.data._data
        bodies: dict[int, int] = state["bodies"]  # type: ignore[assignment]
        for i in range(data.ncon):
            contact = data.contact[i]
            pair = []
            for geom in (contact.geom1, contact.geom2):
                name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom) or f"geom{geom}"
                pair.append((name, bodies.get(int(model.geom_bodyid[geom]))))
            robot = [name for name, k in pair if k is None and name.startswith(("gripper0_", "robot0_"))]
            objects = [k for _, k in pair if k is not None]
            if len(robot) == 1 and len(objects) == 1:
                grip = min(float(scene.eef_pose(arm)[0][2]) for arm in ("right", "left"))  # the arm that came down
                touches.setdefault(objects[0], []).append((robot[0], grip))

    def recording_execute(scene: BaxterScene, pose_base, opening_m: float):
        touches.clear()
        state["bodies"] = _object_of_body(scene)
        centres = [float(scene.env.sim.data.body_xpos[b][2]) for b in scene.object_body_ids]
        outcome = execute(scene, pose_base, opening_m)
        best = answers[-1] if answers else None
        checks = dict(best.checks or {}) if best is not None else {}
        said = ", ".join(f"{name} {checks[name]:.3g}" for name in CHECKS if checks.get(name) is not None)
        print(f"  {outcome.cause} ({outcome.detail}); aimed {outcome.aimed}; {said}", flush=True)
        for k, seen in sorted(touches.items()):
            first, grip = seen[0]
            names = sorted({name for name, _ in seen})
            print(f"    object {k} {scene.object_specs[k].kind}: first {first} with the grip site "
                  f"{(grip - centres[k]) * 100:+.1f} cm above its centre; all {names}", flush=True)  # fmt: skip
        return outcome

    BaxterScene.step, BaxterScene.execute = recording_step, recording_execute
    clear_tables(seeds, ATTEMPTS)


if __name__ == "__main__":
    main([int(seed) for seed in sys.argv[1:]])
