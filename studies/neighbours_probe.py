"""Do cluttered-table failures come from the neighbours? Each grasp executed again with them taken away (issue #32)::

    MUJOCO_GL=egl PYTHONPATH=. .venv-sim/bin/python studies/neighbours_probe.py --out OUT.json SEED …

A diagnostic, not a change. The clearing loop runs on today's defaults (:func:`clients.baxter_sim.clutter.clear_table`,
three objects, at most six attempts). At each attempt with a usable answer, before its grasp is executed, the
simulator's state is saved (``studies/paired_states.py``'s :class:`SavedState`); every object on the table but the
one the grasp aims at (the nearest to its grip site, as the judge takes it) is put aside, the same grasp is executed
and judged (**alone**), and the state is restored. Then the loop's own grasp is executed with the neighbours where
they are (**in place**), and the table goes on as it does. Where a grasp fails in place and lifts alone, the
neighbours made it fail: they were touched on the way down, or held the object back as it rose.

Writes ``OUT.json`` (each attempt's two causes and the aimed object's kind) and prints the counts: in place against
alone, by cause.
"""

from __future__ import annotations

import argparse
import contextlib
import json
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from paired_states import ATTEMPTS, OBJECTS, SavedState  # studies/, the script's own folder

from clients.baxter_sim import clutter
from clients.baxter_sim.grasping import _before, grasp_target
from clients.baxter_sim.scene import BaxterScene
from clients.grasp_client import GraspClient
from clients.robot_client import PollPolicy, select, spawned_service


def run(scene: BaxterScene, client: GraspClient, seeds: list[int]) -> list[dict[str, Any]]:
    """Each table's attempts: ``in_place`` and ``alone`` causes (``alone`` ``None`` without a usable answer)."""
    policy = PollPolicy()
    tables = []
    for seed in seeds:
        alone: list[dict[str, Any]] = []

        def try_alone(number: int, capture: Any, result: Any, excluded: list,
                      alone: list[dict[str, Any]] = alone) -> None:  # fmt: skip
            record: dict[str, Any] = {"number": number, "on_table": len(scene.on_table()), "alone": None}
            if result is not None:
                chosen = select(capture, result, "service")
                _, position, _ = grasp_target(scene, np.asarray(chosen.position_m), np.asarray(chosen.closing_axis))
                aimed = _before(scene, position).aimed
                saved = SavedState.of(scene)
                scene.put_aside([k for k in scene.on_table() if k != aimed])
                outcome = scene.execute(chosen, chosen.opening_m)
                record["alone"], record["aimed"] = str(outcome.cause), aimed
                saved.restore(scene)
            alone.append(record)

        table = clutter.clear_table(scene, client, seed, policy, sleep=lambda _: None, max_objects=OBJECTS,
                                    max_attempts=ATTEMPTS, before_grasp=try_alone)  # fmt: skip
        for record, attempt in zip(alone, table.attempts, strict=True):
            record["in_place"], record["kind"] = attempt.cause, attempt.kind
        tables.append({"seed": seed, "attempts": alone})
        print(f"table {seed}: " + "; ".join(f"{r['in_place']}/{r['alone']}" for r in alone), flush=True)
    return tables


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("seeds", type=int, nargs="+")
    args = parser.parse_args()
    with contextlib.ExitStack() as stack:
        client = GraspClient(stack.enter_context(spawned_service()), timeout=60.0)
        scene = stack.enter_context(BaxterScene(args.seeds[0], objects_per_scene=OBJECTS))
        tables = run(scene, client, args.seeds)
    pairs = Counter((r["in_place"], r["alone"]) for t in tables for r in t["attempts"] if r["alone"] is not None)
    lines = [f"in place {a:12s} alone {b:12s} {n}" for (a, b), n in sorted(pairs.items())]
    print("\n".join(lines))
    args.out.write_text(json.dumps({"tables": tables, "pairs": lines}, indent=1))


if __name__ == "__main__":
    main()
