"""What the service answers about touching objects, with and without ``separate_touching``, on one frame.

Run in the simulator's venv, on tuning seeds only::

    MUJOCO_GL=egl PYTHONPATH=. .venv-sim/bin/python studies/touching_answer_probe.py SEED:ATTEMPTS [SEED:ATTEMPTS …]

For each table (three objects, the default client and model): reset to SEED, run the clutter loop for ATTEMPTS
attempts (:func:`clients.baxter_sim.clutter.clear_table`), capture the table as they left it and ask the service
about that one frame twice, as the clutter loop asks (``max_objects`` 3, the simulated gripper), with
``separate_touching`` off and on. Prints, per answer, every object the service found (its label, pixel box and
area) with its best grasp's probability, execution probability, antipodal angle, edge margin and unseen share (the
last added after ``reports/studies/lift_trace_probe/touching_answer_probe.txt`` was made), to stdout
(``reports/studies/lift_trace_probe/``, ``reports/studies/unseen_veto/``). Nothing is executed after the capture.
"""

from __future__ import annotations

import sys

from tuning_tables import OBJECTS, tuning_tables  # studies/tuning_tables.py, the script's own folder

from clients.baxter_sim import clutter
from clients.robot_client import GRIPPER, PollPolicy


def _describe(grasp: dict) -> str:
    checks = grasp.get("checks") or {}
    execution = grasp.get("execution_probability")
    antipodal, edge = checks.get("antipodal_deg"), checks.get("edge_margin_m")
    unseen = checks.get("unseen_share")
    return (
        f"probability {grasp['probability']:.3f}, execution {'—' if execution is None else f'{execution:.3f}'}, "
        f"antipodal {'—' if antipodal is None else f'{antipodal:.1f}°'}, "
        f"edge margin {'—' if edge is None else f'{edge * 100:.1f} cm'}, "
        f"unseen {'—' if unseen is None else f'{unseen * 100:.0f} %'}"
    )


def main(tables: list[tuple[int, int]]) -> None:
    with tuning_tables([seed for seed, _ in tables]) as (client, scene):
        for seed, attempts in tables:
            if attempts:
                table = clutter.clear_table(scene, client, seed, PollPolicy(), max_attempts=attempts)
                done = [(a.kind, a.cause) for a in table.attempts]
            else:
                scene.reset(seed)
                done = []
            left = [scene.object_specs[k].kind for k in scene.on_table()]
            print(f"table {seed} after {attempts} attempts {done}: on the table {left}", flush=True)
            rgb, depth_m, intrinsics, camera_to_base = scene.capture()
            for separate in (False, True):
                answer = client.grasp(
                    rgb,
                    depth_m,
                    intrinsics,
                    camera_to_base=camera_to_base,
                    gripper=GRIPPER,
                    max_objects=OBJECTS,
                    separate_touching=separate,
                )
                print(f"  separate_touching {str(separate).lower()}: top-1 {_describe(answer.raw['best'])}")
                for found in answer.raw.get("objects", []):
                    print(
                        f"    object {found['label']}, box {found['bbox']}, {found['area_px']} px: best "
                        f"{_describe(found['best'])}",
                        flush=True,
                    )


if __name__ == "__main__":
    main([(int(seed), int(attempts)) for seed, attempts in (arg.split(":") for arg in sys.argv[1:])])
