"""How far down the object the fingertips go on a cluttered table, against the simulator's own geometry.

Run in the simulator's venv, on tuning seeds only::

    MUJOCO_GL=egl PYTHONPATH=. .venv-sim/bin/python studies/grasp_height_probe.py SEED [SEED …]

The robot client chooses the grasp height itself (:func:`clients.baxter_sim.grasping.grasp_target`): the
fingertips go ``GRASP_DEPTH_M`` below the higher of the pose's z and the highest surface its capture saw within
``TOP_RADIUS_M`` of the grasp centre, whichever object that surface belongs to. For every attempt this prints the
heights (world z, metres, above the table top) it used beside the aimed object's true top under the pads' path
(MuJoCo rays cast straight down along the closing axis, ±half the widest opening, at the pad's centre line and
±4 mm across it, counting hits on the aimed object's geoms only) and the highest other object hit by those rays;
then the outcome. ``overlap`` = true top − fingertips: how much of the object the pads can close on.
"""

from __future__ import annotations

import sys

import mujoco
import numpy as np
from tuning_tables import tuning_tables  # studies/tuning_tables.py, the script's own folder

import clients.baxter_sim.clutter as clutter
import clients.baxter_sim.grasping as grasping
from clients.baxter_sim.scene import TABLE_TOP_Z, BaxterScene
from clients.robot_client import PollPolicy

ATTEMPTS = 4
HALF_SPAN_M = 0.03
ACROSS_M = (-0.004, 0.0, 0.004)


def _tops_under_pads(scene: BaxterScene, centre_xy: np.ndarray, closing_xy: np.ndarray) -> tuple[float, float]:
    """(aimed object's highest hit, highest hit on any other object), world z, NaN where none."""
    model, data = scene.env.sim.model._model, scene.env.sim.data._data
    positions = scene.object_positions()
    aimed = int(np.argmin(np.linalg.norm(positions[:, :2] - centre_xy, axis=1)))
    bodies = list(scene.object_body_ids)
    axis = closing_xy / np.linalg.norm(closing_xy)
    across = np.array([-axis[1], axis[0]])
    geom = np.zeros(1, dtype=np.int32)
    own, other = np.nan, np.nan
    for s in np.linspace(-HALF_SPAN_M, HALF_SPAN_M, 25):
        for t in ACROSS_M:
            xy = centre_xy + s * axis + t * across
            start = np.array([xy[0], xy[1], TABLE_TOP_Z + 0.5])
            distance = mujoco.mj_ray(model, data, start, np.array([0.0, 0.0, -1.0]), None, 1, -1, geom)
            if distance < 0 or geom[0] < 0:
                continue
            body = int(model.geom_bodyid[geom[0]])
            while body not in bodies and body != 0:
                body = int(model.body_parentid[body])
            if body == 0:
                continue
            z = float(start[2] - distance)
            if bodies.index(body) == aimed:
                own = z if np.isnan(own) else max(own, z)
            else:
                other = z if np.isnan(other) else max(other, z)
    return own, other


def main(seeds: list[int]) -> None:
    target = grasping.grasp_target
    chosen: list[dict[str, float]] = []

    def watched_target(scene, position_base, closing_base, arm=None):
        got = target(scene, position_base, closing_base, arm)
        if arm is None:  # the first call of an attempt (before any arm moves)
            base_to_world = scene.base_to_world()
            top = base_to_world[:3, :3] @ np.asarray(position_base) + base_to_world[:3, 3]
            closing = (base_to_world[:3, :3] @ np.asarray(closing_base))[:2]
            seen = scene.top_near(top[:2], radius_m=grasping.TOP_RADIUS_M)
            own, other = _tops_under_pads(scene, got[1][:2], closing)
            tip = got[1][2] - grasping.TIP_BEYOND_SITE_M
            chosen.append({"pose": top[2], "seen": np.nan if seen is None else seen, "tip": tip, "own": own,
                           "other": other})  # fmt: skip
        return got

    grasping.grasp_target = watched_target
    rows: list[tuple[str, dict[str, float]]] = []
    with tuning_tables(seeds) as (client, scene):
        for seed in seeds:
            chosen.clear()
            table = clutter.clear_table(scene, client, seed, PollPolicy(), max_attempts=ATTEMPTS)
            heights = iter(chosen)
            for attempt in table.attempts:
                if attempt.cause == "no_detection":
                    continue
                h = {k: (v - TABLE_TOP_Z) * 100 for k, v in next(heights).items()}
                rows.append((attempt.cause, h))
                print(f"table {seed} attempt {attempt.number} {attempt.kind} {attempt.cause}: cm above the table: "
                      f"pose {h['pose']:.1f}, seen {h['seen']:.1f}, tips {h['tip']:.1f}, true top {h['own']:.1f}, "
                      f"other {h['other']:.1f}; overlap {h['own'] - h['tip']:.1f}", flush=True)  # fmt: skip
    print("overlap (true top − fingertips, cm) by outcome:")
    for cause in sorted({c for c, _ in rows}):
        overlaps = np.array([h["own"] - h["tip"] for c, h in rows if c == cause])
        raised = np.array([h["seen"] - h["own"] for c, h in rows if c == cause])
        short, high = int(np.sum(overlaps < 1.5)), int(np.sum(raised > 1.0))
        print(f"  {cause}: {overlaps.size} attempts; overlap median {np.nanmedian(overlaps):.1f}, under 1.5 cm "
              f"{short}; seen top above the true top by > 1 cm: {high}")  # fmt: skip


if __name__ == "__main__":
    main([int(seed) for seed in sys.argv[1:]])
