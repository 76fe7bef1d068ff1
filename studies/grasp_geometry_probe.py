"""Where, on the object, the fingers really closed: the grasp in the aimed object's own frame, from the simulator.

Run in the simulator's venv, on tuning seeds only::

    MUJOCO_GL=egl PYTHONPATH=. .venv-sim/bin/python studies/grasp_geometry_probe.py SEED [SEED …]

For each table (three objects, the default client and model, at most four attempts), at the control step the
gripper is told to close: the grip site's position and closing axis (the site frame's x axis; the sign does not
matter) in the frame of the object the attempt aimed at, as the simulator has it at that moment. Printed per
attempt, one line (``attempt …``): the outcome; the object's kind and its upright flag (body z within 25° of the
world's); the closing axis's angle to the nearest of the object's horizontal body axes (degrees: 0 is square to a
box's faces, 45 across its corners); the grip site's offset from the object's vertical axis across the closing
axis and along it (millimetres); for a box, its width along the closing axis (centimetres); and the checks the
service answered (``antipodal_deg``, ``centre_offset_m``, ``width_m``, ``edge_margin_m``). A diagnostic: no setting
is chosen on it (``reports/studies/grasp_geometry_probe/``).
"""

from __future__ import annotations

import sys

import numpy as np
from tuning_tables import clear_tables, recorded_answers  # studies/tuning_tables.py, the script's own folder

from clients.baxter_sim.scene import BaxterScene

ATTEMPTS = 4
#: What the probe prints of the answered grasp's checks.
CHECKS = ("antipodal_deg", "centre_offset_m", "width_m", "edge_margin_m")
#: An object counts as upright when its body z axis is within this many degrees of the world's.
UPRIGHT_DEG = 25.0


def in_object_frame(position: np.ndarray, closing: np.ndarray, centre: np.ndarray, rotation: np.ndarray):
    """The grip site's offset (across, along the closing axis; metres) from the object's vertical axis and the
    closing axis's angle (degrees, 0–45) to the nearest horizontal body axis, in the object's frame."""
    offset = rotation.T @ (position - centre)
    axis = rotation.T @ closing
    axis_xy = axis[:2] / max(np.linalg.norm(axis[:2]), 1e-9)
    along = float(offset[:2] @ axis_xy)
    across = float(abs(offset[0] * axis_xy[1] - offset[1] * axis_xy[0]))
    angle = float(np.degrees(np.arctan2(abs(axis_xy[1]), abs(axis_xy[0]))))
    return across, along, min(angle, 90.0 - angle), axis_xy


def main(seeds: list[int]) -> None:
    step, execute = BaxterScene.step, BaxterScene.execute
    answers = recorded_answers()
    state: dict[str, object] = {}

    def recording_step(scene: BaxterScene) -> None:
        if "close" not in state:
            for arm in ("right", "left"):
                if scene.gripper_action[arm] > 0:
                    data = scene.env.sim.data
                    ids = scene.object_body_ids
                    state["close"] = (
                        *scene.eef_pose(arm),
                        np.array(data.body_xpos[ids]),
                        np.array(data.body_xmat[ids]).reshape(-1, 3, 3),
                    )
                    break
        step(scene)

    def recording_execute(scene: BaxterScene, pose_base, opening_m: float):
        state.clear()
        outcome = execute(scene, pose_base, opening_m)
        best = answers[-1] if answers else None
        checks = dict(best.checks or {}) if best is not None else {}
        said = ", ".join(f"{name} {checks[name]:.3g}" for name in CHECKS if checks.get(name) is not None)
        k = outcome.aimed
        if "close" not in state or k is None:
            print(f"attempt {outcome.cause}: never closed ({outcome.detail}); {said}", flush=True)
            return outcome
        position, site_rotation, centres, rotations = state["close"]  # type: ignore[misc]
        spec = scene.object_specs[k]
        across, along, angle, axis_xy = in_object_frame(position, site_rotation[:, 0], centres[k], rotations[k])
        upright = float(np.degrees(np.arccos(np.clip(rotations[k][2, 2], -1, 1)))) < UPRIGHT_DEG
        size = "" if spec.size is None else " size " + ",".join(f"{v * 100:.1f}" for v in spec.size) + " cm"
        width = ""
        if spec.kind == "box" and spec.size is not None:
            hx, hy = spec.size[0], spec.size[1]
            width = f"; box width along closing {2 * (hx * abs(axis_xy[0]) + hy * abs(axis_xy[1])) * 100:.2f} cm"
        print(f"attempt {outcome.cause}: {spec.kind}{size} upright {upright}; angle to body axes {angle:.1f} deg; "
              f"offset across {across * 1000:.1f} mm, along {along * 1000:+.1f} mm{width}; {said}",
              flush=True)  # fmt: skip
        return outcome

    BaxterScene.step, BaxterScene.execute = recording_step, recording_execute
    clear_tables(seeds, ATTEMPTS)


if __name__ == "__main__":
    main([int(seed) for seed in sys.argv[1:]])
