"""What the execution stage chose from: every answer's top 20 on the tuning tables, as the clutter loop asked them.

Run in the simulator's venv, on tuning seeds only::

    MUJOCO_GL=egl PYTHONPATH=. .venv-sim/bin/python studies/pool_probe.py SEED [SEED …]

Each table (three objects, the default client and model, at most six attempts) is cleared by
:func:`clients.baxter_sim.clutter.clear_table` with every request sent with ``top_k`` 20. The best is the same as
with the client's ``top_k`` 1: the stage orders a pool of at least :data:`app.core.execution_ranking.POOL` either
way. Prints, per table, its attempts; and for each executed attempt that failed or whose grasp's antipodal angle was
30° or more, the answered grasps as ``antipodal°/execution probability``, the best first, to stdout
(``reports/studies/square_to_outline/pool_probe.txt``). Nothing else is changed.
"""

from __future__ import annotations

import sys
from typing import Any

from tuning_tables import tuning_tables  # studies/tuning_tables.py, the script's own folder

from clients.baxter_sim import clutter
from clients.grasp_client import GraspClient
from clients.robot_client import PollPolicy

#: How many grasps each request asks for.
POOL_ASKED = 20
#: An executed grasp at least this far from square (degrees) is printed with its pool even when it lifted.
ASKEW_DEG = 30.0


def _describe(grasp: dict[str, Any]) -> str:
    checks = grasp.get("checks") or {}
    antipodal, execution = checks.get("antipodal_deg"), grasp.get("execution_probability")
    vetoed = "V" if checks.get("vetoed") else ""
    angle = "—" if antipodal is None else f"{antipodal:.1f}"
    return f"{angle}/{'—' if execution is None else f'{execution:.2f}'}{vetoed}"


def main(seeds: list[int]) -> None:
    answers: list[dict[str, Any]] = []
    ask = GraspClient.grasp

    def asking_for_the_pool(self: GraspClient, *args: Any, **kwargs: Any) -> Any:
        kwargs["top_k"] = POOL_ASKED
        result = ask(self, *args, **kwargs)
        answers.append(result.raw)
        return result

    GraspClient.grasp = asking_for_the_pool  # type: ignore[method-assign]
    lengths: list[int] = []
    with tuning_tables(seeds) as (client, scene):
        for seed in seeds:
            start = len(answers)
            table = clutter.clear_table(scene, client, seed, PollPolicy(), max_attempts=6)
            print(f"table {seed}: {[(a.kind, a.cause) for a in table.attempts]}", flush=True)
            asked = start
            for attempt in table.attempts:
                asked += attempt.polls
                if attempt.cause == "no_detection":
                    continue
                grasps = answers[asked - 1]["grasps"]
                lengths.append(len(grasps))
                antipodal = (grasps[0].get("checks") or {}).get("antipodal_deg")
                if attempt.cause != "success" or (antipodal is not None and antipodal >= ASKEW_DEG):
                    pool = " ".join(_describe(g) for g in grasps[1:])
                    print(f"  attempt {attempt.number} {attempt.cause} {attempt.kind}: best {_describe(grasps[0])}; "
                          f"then {pool or 'none'}", flush=True)  # fmt: skip
    short = sum(n <= 3 for n in lengths)
    print(f"{len(lengths)} executed answers; {short} with at most 3 grasps answered (of {POOL_ASKED} asked)")


if __name__ == "__main__":
    main([int(seed) for seed in sys.argv[1:]])
