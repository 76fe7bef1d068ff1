"""The service's next answers tried on the same table states: how often a lower answer lifts where its best fails
(issue #32)::

    MUJOCO_GL=egl PYTHONPATH=. .venv-sim/bin/python studies/state_candidates.py --answers K [--finger-ranges RANGES]
        [--no-exclude-failed] --out OUT.json SEED …
    PYTHONPATH=. .venv-sim/bin/python studies/state_candidates.py --report OUT.json [OUT.json …]

The clearing loop is the defaults' (this process's settings), exactly as
:func:`clients.baxter_sim.clutter.clear_table` runs it: three objects a table, at most six attempts, the fingers
ranged as ``--finger-ranges`` says (the scene's default unless told; the requests send the span they reach). At each
attempt, once the service has answered and before its grasp is executed, the simulator's whole state is saved
(``paired_states.SavedState``). The service is then asked again about the same capture with its earlier answers as
``exclude`` (the field a robot sends for grasps it will not try again), up to ``K − 1`` times: each answer is the
service's best among the candidates not matching an earlier one, posed and checked as the service poses its best,
and passed by the client's floor as the loop passes it. Each is executed and judged from the saved state, which is
restored after it. Then the loop's own grasp (answer 1) is executed and decides how the table goes on. Answer 1's
outcome is the loop's.

Writes ``OUT.json``: per state, each answer's rank, cause, rise, probability, ranking score, execution probability,
rectangle and checks; and the loop's summary (:func:`summarise_tables`). Prints per table the causes by rank, then
the totals: states, the loop's lifted, the states where some answer of the first k lifted (k = 1 … K), the
share lifted at each rank, how often the later answers lifted where the first lifted and where it failed, and how
many of the loop's failed states a later answer rescued. ``--report`` prints the totals of runs made in parts,
joined. A measurement, like the robot client: a study's plan says which seeds (the collection range, for anything
fitted on it).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from pathlib import Path
from typing import Any

from fit_answer_reranker import answer_record  # studies/fit_answer_reranker.py, the script's own folder
from paired_states import SavedState, next_answers  # studies/paired_states.py, the script's own folder

from clients.baxter_sim import clutter
from clients.baxter_sim.scene import DEFAULT_FINGER_RANGES, FINGER_RANGES, BaxterScene
from clients.grasp_client import GraspClient
from clients.robot_client import GRIPPER, PollPolicy, select, sim_gripper, spawned_service

OBJECTS = 3
ATTEMPTS = 6


def run(
    scene: BaxterScene,
    client: GraspClient,
    seeds: list[int],
    answers: int,
    gripper: str = GRIPPER,
    exclude_failed: bool = True,
) -> list[dict[str, Any]]:
    """Each table's states (see the module docstring), ``answers`` answers a state at most, every request sending
    ``gripper``; ``exclude_failed``: the loop's, as :func:`clients.baxter_sim.clutter.clear_table` takes it (the
    later answers exclude what the loop's request did, too)."""
    policy = PollPolicy()
    tables = []
    for seed in seeds:
        states: list[dict[str, Any]] = []

        def try_next(number: int, capture: Any, result: Any, excluded: list,
                     states: list[dict[str, Any]] = states) -> None:  # fmt: skip
            state: dict[str, Any] = {"number": number, "on_table": len(scene.on_table()), "answers": []}
            states.append(state)
            if result is None:
                return
            state["answers"].append(answer_record(1, result))
            saved = SavedState.of(scene)
            later = next_answers(scene, client, capture, policy, result, answers, gripper, excluded)[1:]
            for rank, answer in enumerate(later, start=2):
                chosen = select(capture, answer, "service")
                outcome = scene.execute(chosen, chosen.opening_m)
                record = answer_record(rank, answer)
                record["cause"], record["lift_m"] = str(outcome.cause), outcome.to_json()["lift_m"]
                state["answers"].append(record)
                saved.restore(scene)

        table = clutter.clear_table(scene, client, seed, policy, sleep=lambda _: None, max_objects=OBJECTS,
                                    max_attempts=ATTEMPTS, before_grasp=try_next, gripper=gripper,
                                    exclude_failed=exclude_failed)  # fmt: skip
        for state, attempt in zip(states, table.attempts, strict=True):
            state["loop"] = attempt.cause
            if state["answers"]:
                state["answers"][0]["cause"] = attempt.cause
                state["answers"][0]["lift_m"] = attempt.outcome.get("lift_m", 0.0)
        tables.append({"seed": seed, "states": states, "table": table})
        causes = "; ".join(",".join(a["cause"] for a in s["answers"]) or "-" for s in states)
        print(f"table {seed}: {causes}", flush=True)
    return tables


def report(tables: list[dict[str, Any]]) -> list[str]:
    """The totals' lines (see the module docstring)."""
    states = [s for t in tables for s in t["states"]]
    most = max((len(s["answers"]) for s in states), default=0)
    lifted = sum(s["loop"] == "success" for s in states)
    lines = [f"{len(states)} states on {len(tables)} tables; the loop lifted {lifted}"]
    for k in range(1, most + 1):
        some = sum(any(a["cause"] == "success" for a in s["answers"][:k]) for s in states)
        at = [s["answers"][k - 1] for s in states if len(s["answers"]) >= k]
        at_k = sum(a["cause"] == "success" for a in at)
        lines.append(f"answers 1..{k}: some lifted in {some}/{len(states)} states; answer {k} lifted {at_k}/{len(at)}")
    for first in (True, False):
        later = [a for s in states if s["answers"] and (s["loop"] == "success") == first for a in s["answers"][1:]]
        lifted_later = sum(a["cause"] == "success" for a in later)
        lines.append(
            f"where answer 1 {'lifted' if first else 'failed'}, later answers lifted {lifted_later}/{len(later)}"
        )
    failed = [s for s in states if s["loop"] != "success"]
    rescued = sum(any(a["cause"] == "success" for a in s["answers"][1:]) for s in failed)
    answered = sum(bool(s["answers"]) for s in failed)
    lines.append(
        f"of the {len(failed)} states the loop failed ({answered} with an answer), a later answer lifted in {rescued}"
    )
    return lines


def main(argv: list[str]) -> None:
    if argv[:1] == ["--report"]:
        tables = [t for path in argv[1:] for t in json.loads(Path(path).read_text())["tables"]]
        print("\n".join(report(tables)))
        return
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--answers", type=int, default=5, help="answers tried a state at most (the loop's is one)")
    parser.add_argument("--finger-ranges", choices=FINGER_RANGES, default=DEFAULT_FINGER_RANGES,
                        help="the simulated fingers' ranges (the requests send the span they reach)")  # fmt: skip
    parser.add_argument("--exclude-failed", action=argparse.BooleanOptionalAction, default=True,
                        help="the loop sends its table's failed grasps as exclude (the default; the committed "
                        "states were made without)")  # fmt: skip
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("seeds", type=int, nargs="+")
    args = parser.parse_args(argv)
    if args.answers < 1:
        parser.error("--answers must be at least 1")
    with contextlib.ExitStack() as stack:
        client = GraspClient(stack.enter_context(spawned_service()), timeout=60.0)
        scene = stack.enter_context(BaxterScene(args.seeds[0], objects_per_scene=OBJECTS,
                                                finger_ranges=args.finger_ranges))  # fmt: skip
        tables = run(scene, client, args.seeds, args.answers, sim_gripper(args.finger_ranges), args.exclude_failed)
    lines = report(tables)
    print("\n".join(lines))
    summary = clutter.summarise_tables([t["table"] for t in tables], answers=args.answers)
    states = [{"seed": t["seed"], "states": t["states"]} for t in tables]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"answers": args.answers, "report": lines, "tables": states, "loop": summary},
                                   indent=1, default=str))  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:])
