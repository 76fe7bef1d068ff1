"""Two service configurations' grasps compared on the same table states (issue #32)::

    MUJOCO_GL=egl PYTHONPATH=. .venv-sim/bin/python studies/paired_states.py
        (--arm-b NAME=VALUE … | --b-separate-touching | --b-rerank RERANKER.json | --b-finger-ranges RANGES |
         --b-preshape CLEARANCE_M | --b-arm-tracking TRACKING | --b-send-floor | --self-check) [--b-gripper JSON]
        [--finger-ranges RANGES] [--arm-tracking TRACKING] [--no-exclude-failed] --out OUT.json SEED …
    PYTHONPATH=. .venv-sim/bin/python studies/paired_states.py --report OUT.json [OUT.json …]

The clearing loop is arm A's, the service with this process's settings (the defaults), exactly as
:func:`clients.baxter_sim.clutter.clear_table` runs it: three objects a table, the default client, at most six
attempts, the fingers ranged as ``--finger-ranges`` says (the scene's default unless told), the requests sending the
span they reach. At each attempt, once A has answered and before its grasp is executed, the simulator's whole state
is saved (all of MuJoCo's data, what a step left derived included, and the scene's own: the arms' targets, the
grippers' commands and their actuators' state, the objects put aside; until 2026-12-25's second stop only the
integration state, recomputed on restore, so a capture right after a restore, where A had no answer, could differ
from the plain loop's: ``reports/studies/floor_sent/``). Arm B's service, started with the settings ``--arm-b``
names beside the same defaults, is asked about the same capture, as the loop asks (its probability floor, and the
table's failed grasps as ``exclude``, included; with
``--b-separate-touching``, B is the defaults and its requests ask the service to split objects that touch; with
``--b-gripper``, its requests send that gripper instead of the loop's; with ``--b-rerank``, B is the defaults asked
up to ``--b-answers`` times with its earlier answers as ``exclude``, as ``studies/state_candidates.py`` asks, and
the answer the re-ranker of ``studies/fit_answer_reranker.py`` scores highest is B's; with ``--b-finger-ranges``, B
is the defaults' service told the gripper those ranges span (:func:`clients.robot_client.sim_gripper`, unless
``--b-gripper`` says otherwise), and its grasp is executed with the fingers' actuators ranged so
(:meth:`~clients.baxter_sim.scene.BaxterScene.fingers_use`, A's ranges back after the restore); with
``--b-preshape``, B's grasp is A's answer, executed with the fingers standing its ``checks.width_m`` and that
clearance a side apart on the way down instead of fully open (:func:`clients.robot_client.preshape_width_m`); with
``--b-arm-tracking``, B is the defaults' service and its grasp is executed with the arms following their targets
so (the scene's ``arm_tracking``, A's back after the restore; ``--arm-tracking`` sets A's); with
``--b-send-floor``, B is the defaults' service asked with the loop's probability floor as ``min_probability``
(:attr:`clients.robot_client.PollPolicy.send_floor`); its
grasp is executed and judged; the state is restored; then A's grasp is executed, and A's outcome decides how the
table goes on. So both arms' grasps meet every table state A's loop reached, and nothing either grasp did to the
table carries into the other's figure. Where both arms answer the same grasp (the same pose and opening) with the
same fingers, B's outcome is A's and its execution is skipped. ``--self-check`` makes arm B arm A itself: its grasp
executed from the saved state, then again after the restore, which must agree (cause, and rise to the 0.1 mm an
outcome records), or the restore is not exact.

Writes ``OUT.json`` (each state's two causes, and the loop's own summary, :func:`summarise_tables`) and prints per
table the states both ways, then the totals: A's and B's lifted / states, the discordant pairs, and B − A per state
with its 95 % bootstrap interval over the tables (``studies/paired_tables.py``'s). ``--report`` prints the totals
of runs made in parts, joined. Any seeds may be given: it is a measurement, like the robot client; a study's plan
says which.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import dataclasses
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from fit_answer_reranker import answer_record, answer_row, score  # studies/, the script's own folder
from paired_tables import bootstrap_difference  # studies/paired_tables.py, the script's own folder

from clients.baxter_sim import clutter
from clients.baxter_sim.scene import (
    ARM_TRACKINGS,
    DEFAULT_ARM_TRACKING,
    DEFAULT_FINGER_RANGES,
    FINGER_RANGES,
    BaxterScene,
)
from clients.grasp_client import GraspClient
from clients.robot_client import GRIPPER, PollPolicy, poll, preshape_width_m, select, sim_gripper, spawned_service

OBJECTS = 3
ATTEMPTS = 6


@dataclass
class SavedState:
    """The scene at one instant: MuJoCo's whole data (its integration state and everything derived from it), and
    what the scene and robosuite keep beside it."""

    data: Any  # mujoco.MjData
    python: dict[str, Any]
    grippers: dict[str, Any]
    timestep: int

    @classmethod
    def of(cls, scene: BaxterScene) -> SavedState:
        # The whole of MuJoCo's data, not only its integration state: what a step leaves derived (body positions,
        # what a render draws) lags its integration, and a restore that recomputed it (mj_forward) would show the
        # next capture a scene the plain loop never sees (`reports/studies/floor_sent/`).
        data = copy.copy(scene.env.sim.data._data)  # MjData's copy: every field (mj_copyData)
        python = copy.deepcopy(
            {
                "targets": scene.targets,
                "gripper_action": scene.gripper_action,
                "aside": scene.put_aside_indices,
                "tracking_offsets": scene.tracking_offsets,
            }
        )
        grippers = {arm: np.copy(g.current_action) for arm, g in scene.gripper_models.items()}
        return cls(data, python, grippers, int(scene.env.timestep))

    def restore(self, scene: BaxterScene) -> None:
        _copy_data_into(scene.env.sim.data._data, self.data)
        scene.targets = copy.deepcopy(self.python["targets"])
        scene.gripper_action = copy.deepcopy(self.python["gripper_action"])
        scene.put_aside_indices = list(self.python["aside"])
        scene.tracking_offsets = copy.deepcopy(self.python["tracking_offsets"])
        for arm, action in self.grippers.items():
            scene.gripper_models[arm].current_action = np.copy(action)
        scene.env.timestep = self.timestep


def _copy_data_into(live: Any, saved: Any) -> None:
    """MuJoCo's data ``saved`` into ``live`` (the simulator's own object, which robosuite holds on to): the full
    physics state with ``mj_setState``, then every other array of the same shape in place (what a step left
    derived: poses, what a render draws). Arrays sized by the step's own constraints, where their sizes differ, are
    left: the next step recomputes them before it reads them."""
    model = live.model
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, full))
    mujoco.mj_getState(model, saved, state, full)
    mujoco.mj_setState(model, live, state, full)
    for name in dir(saved):
        if name.startswith("_"):
            continue
        value = getattr(saved, name)
        if isinstance(value, np.ndarray) and value.size:
            target = getattr(live, name)
            if isinstance(target, np.ndarray) and target.shape == value.shape and target.flags.writeable:
                target[...] = value


def _same_grasp(a: Any, b: Any) -> bool:
    return bool(
        np.allclose(a.position_m, b.position_m, atol=1e-9)
        and np.allclose(a.closing_axis, b.closing_axis, atol=1e-9)
        and abs(a.opening_m - b.opening_m) < 1e-9
    )


def run(
    scene: BaxterScene,
    a: GraspClient,
    b: GraspClient | None,
    seeds: list[int],
    b_separate_touching: bool = False,
    b_gripper: str = GRIPPER,
    gripper: str = GRIPPER,
    b_reranker: dict[str, Any] | None = None,
    b_answers: int = 5,
    b_finger_ranges: str | None = None,
    b_preshape_m: float | None = None,
    exclude_failed: bool = True,
    b_arm_tracking: str | None = None,
    b_send_floor: bool = False,
) -> list[dict[str, Any]]:
    """Each table's states (see the module docstring); ``b`` ``None``: the self-check; ``b_separate_touching``:
    arm B's requests split touching objects; ``b_gripper``: the gripper they send (``gripper`` the loop's);
    ``b_reranker``: B's answer is
    the best scored of up to ``b_answers``; ``b_finger_ranges``: the fingers' ranges B's grasp is executed with
    (``None``: the scene's own, A's); ``b_preshape_m``: B executes A's answer with the fingers pre-shaped, that
    clearance a side (see the module docstring); ``exclude_failed``: the loop's, as
    :func:`clients.baxter_sim.clutter.clear_table` takes it; ``b_arm_tracking``: how the arms follow their targets
    in B's grasp (``None``: the scene's own, A's); ``b_send_floor``: B's requests send the loop's floor."""
    widest_m = float(json.loads(gripper)["max_opening_m"])
    b_fingers = scene.finger_ranges if b_finger_ranges is None else b_finger_ranges
    a_tracking = scene.arm_tracking
    b_tracking = a_tracking if b_arm_tracking is None else b_arm_tracking
    policy = PollPolicy()
    b_policy = dataclasses.replace(policy, send_floor=b_send_floor)
    tables = []
    for seed in seeds:
        states: list[dict[str, Any]] = []

        def try_arm_b(number: int, capture: Any, result: Any, excluded: list,
                      states: list[dict[str, Any]] = states) -> None:  # fmt: skip
            saved = SavedState.of(scene)
            state: dict[str, Any] = {"number": number, "on_table": len(scene.on_table())}
            if b is None or b_preshape_m is not None:
                answer = result
            elif b_reranker is not None:
                answer = _reranked(scene, b, capture, policy, result, b_reranker, b_answers, state, b_gripper,
                                   excluded)  # fmt: skip
            else:
                answer, _, _, _ = poll(scene, b, capture, b_policy, sleep=lambda _: None, max_objects=OBJECTS,
                                       gripper=b_gripper, separate_touching=b_separate_touching,
                                       exclude=excluded or None)  # fmt: skip
            chosen_a = None if result is None else select(capture, result, "service")
            chosen_b = None if answer is None else select(capture, answer, "service")
            if chosen_b is None:
                state["b"] = "no_detection"
            elif (
                b is not None
                and chosen_a is not None
                and b_fingers == scene.finger_ranges
                and b_tracking == a_tracking
                and b_preshape_m is None
                and _same_grasp(chosen_a, chosen_b)
            ):
                state["b"] = "same"
            else:
                scene.fingers_use(b_fingers)
                scene.arm_tracking = b_tracking
                preshape = None if b_preshape_m is None else preshape_width_m(answer, b_preshape_m, widest_m)
                outcome = scene.execute(chosen_b, chosen_b.opening_m, preshape)
                if preshape is not None:
                    state["b_preshape_m"] = round(preshape, 4)
                state["b"], state["b_lift_m"] = str(outcome.cause), outcome.to_json()["lift_m"]
                state["b_checks"] = dict(answer.best.checks or {})
            saved.restore(scene)
            scene.fingers_use(scene.finger_ranges)
            scene.arm_tracking = a_tracking
            states.append(state)

        table = clutter.clear_table(scene, a, seed, policy, sleep=lambda _: None, max_objects=OBJECTS,
                                    max_attempts=ATTEMPTS, before_grasp=try_arm_b, gripper=gripper,
                                    exclude_failed=exclude_failed)  # fmt: skip
        for state, attempt in zip(states, table.attempts, strict=True):
            state["a"] = attempt.cause
            state["a_lift_m"] = attempt.outcome.get("lift_m", 0.0)
            if state["b"] == "same":
                state["b"], state["b_lift_m"] = state["a"], state["a_lift_m"]
        tables.append({"seed": seed, "states": states, "table": table})
        print(f"table {seed}: A {[s['a'] for s in states]}; B {[s['b'] for s in states]}", flush=True)
    return tables


def next_answers(scene: BaxterScene, client: GraspClient, capture: Any, policy: PollPolicy, first: Any,
                 answers: int, gripper: str = GRIPPER, excluded: list | tuple = ()) -> list[Any]:  # fmt: skip
    """``first`` and up to ``answers`` − 1 more answers about ``capture``, each asked (sending ``gripper``) with
    ``excluded`` (what the loop's own request excluded: the table's failed grasps) and the earlier answers as
    ``exclude``, and passed by ``policy``'s floor as the loop passes its own (the first refused ends them)."""
    found = [first]
    while len(found) < answers:
        exclude = [*excluded, *(a.best.rectangle for a in found)]
        answer, _, _, _ = poll(scene, client, capture, policy, sleep=lambda _: None, max_objects=OBJECTS,
                               exclude=exclude, gripper=gripper)  # fmt: skip
        if answer is None:
            break
        found.append(answer)
    return found


def _reranked(scene: BaxterScene, client: GraspClient, capture: Any, policy: PollPolicy, first: Any,
              reranker: dict[str, Any], answers: int, state: dict[str, Any],
              gripper: str = GRIPPER, excluded: list | tuple = ()) -> Any:  # fmt: skip
    """Of :func:`next_answers` (asked sending ``gripper`` and ``excluded``), the one ``reranker`` scores highest
    (``None`` when ``first`` is); its rank goes in ``state``."""
    if first is None:
        return None
    found = next_answers(scene, client, capture, policy, first, answers, gripper, excluded)
    scores = score(reranker, np.array([answer_row(answer_record(k + 1, a)) for k, a in enumerate(found)]))
    state["b_rank"] = int(np.argmax(scores)) + 1
    return found[state["b_rank"] - 1]


def report(tables: list[dict[str, Any]], self_check: bool) -> list[str]:
    """The totals' lines (see the module docstring)."""
    states = [s for t in tables for s in t["states"]]
    a = sum(s["a"] == "success" for s in states)
    b = sum(s["b"] == "success" for s in states)
    only_b = sum(s["b"] == "success" and s["a"] != "success" for s in states)
    only_a = sum(s["a"] == "success" and s["b"] != "success" for s in states)
    lines = [f"{len(states)} states on {len(tables)} tables: A lifted {a}, B lifted {b}",
             f"discordant: B lifted where A did not {only_b}, A where B did not {only_a}"]  # fmt: skip
    if self_check:
        executed = [s for s in states if s["a"] != "no_detection"]
        agree = sum(s["a"] == s["b"] and s["a_lift_m"] == s["b_lift_m"] for s in executed)
        lines.append(f"self-check: {agree}/{len(executed)} executed states gave the same cause and rise both times")
    per_table = [(sum(s[arm] == "success" for s in t["states"]), len(t["states"])) for arm in "ab" for t in tables]
    difference, low, high = bootstrap_difference(per_table[: len(tables)], per_table[len(tables) :])
    lines.append(f"per state, B minus A: {difference:+.1f} points, 95 % bootstrap interval [{low:+.1f}, {high:+.1f}]")
    return lines


def main(argv: list[str]) -> None:
    if argv[:1] == ["--report"]:
        records = [json.loads(Path(path).read_text()) for path in argv[1:]]
        tables = [t for record in records for t in record["tables"]]
        print("\n".join(report(tables, any(r.get("loop", {}).get("self_check") for r in records))))
        return
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    arm = parser.add_mutually_exclusive_group(required=True)
    arm.add_argument("--arm-b", nargs="+", metavar="NAME=VALUE", help="arm B's service settings")
    arm.add_argument("--b-separate-touching", action="store_true", help="arm B's requests split touching objects")
    arm.add_argument("--b-rerank", type=Path, metavar="RERANKER.json", help="arm B re-ranks the first answers")
    arm.add_argument("--b-finger-ranges", choices=FINGER_RANGES, help="the fingers' ranges of arm B's grasps")
    arm.add_argument("--b-preshape", type=float, metavar="CLEARANCE_M", help="arm B: A's answer, the fingers "
                     "opened to its width and this clearance a side")  # fmt: skip
    arm.add_argument("--b-arm-tracking", choices=ARM_TRACKINGS, help="how the arms follow their targets in arm B's "
                     "grasps")  # fmt: skip
    arm.add_argument("--b-send-floor", action="store_true", help="arm B: the defaults' service asked with the loop's "
                     "probability floor as min_probability")  # fmt: skip
    arm.add_argument("--self-check", action="store_true", help="arm B is arm A: the restore must be exact")
    parser.add_argument("--b-answers", type=int, default=5, help="with --b-rerank: answers asked for at most")
    parser.add_argument("--b-gripper", metavar="JSON", help="the gripper arm B's requests send (default: A's, or "
                        "what --b-finger-ranges spans)")  # fmt: skip
    parser.add_argument("--finger-ranges", choices=FINGER_RANGES, default=DEFAULT_FINGER_RANGES,
                        help="the fingers' ranges of the loop's (arm A's) grasps")  # fmt: skip
    parser.add_argument("--arm-tracking", choices=ARM_TRACKINGS, default=DEFAULT_ARM_TRACKING,
                        help="how the arms follow their targets in the loop's (arm A's) grasps")  # fmt: skip
    parser.add_argument("--exclude-failed", action=argparse.BooleanOptionalAction, default=True,
                        help="the loop sends its table's failed grasps as exclude (the default; the runs before "
                        "reports/studies/exclude_failed_span/ were made without)")  # fmt: skip
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("seeds", type=int, nargs="+")
    args = parser.parse_args(argv)
    settings = dict(item.split("=", 1) for item in args.arm_b or [])
    gripper = sim_gripper(args.finger_ranges)
    args.b_gripper = args.b_gripper or sim_gripper(args.b_finger_ranges or args.finger_ranges)
    with contextlib.ExitStack() as stack:
        a = GraspClient(stack.enter_context(spawned_service()), timeout=60.0)
        b = None
        reranker = None if args.b_rerank is None else json.loads(args.b_rerank.read_text())
        same_service = (args.b_finger_ranges, args.b_preshape, args.b_arm_tracking)
        if reranker is not None or args.b_send_floor or any(value is not None for value in same_service):
            b = a  # the defaults' own service: the requests (and the fingers) differ, not the settings
        elif not args.self_check:
            b = GraspClient(stack.enter_context(spawned_service(settings=settings)), timeout=60.0)
        scene = stack.enter_context(BaxterScene(args.seeds[0], objects_per_scene=OBJECTS,
                                                finger_ranges=args.finger_ranges,
                                                arm_tracking=args.arm_tracking))  # fmt: skip
        tables = run(scene, a, b, args.seeds, args.b_separate_touching, args.b_gripper, gripper, reranker,
                     args.b_answers, args.b_finger_ranges, args.b_preshape, args.exclude_failed,
                     args.b_arm_tracking, args.b_send_floor)  # fmt: skip
    lines = report(tables, args.self_check)
    print("\n".join(lines))
    summary = clutter.summarise_tables(
        [t["table"] for t in tables],
        arm_b=settings,
        b_separate_touching=args.b_separate_touching,
        b_gripper=args.b_gripper,
        b_rerank=None if args.b_rerank is None else str(args.b_rerank),
        b_answers=args.b_answers,
        b_finger_ranges=args.b_finger_ranges,
        finger_ranges=args.finger_ranges,
        b_preshape=args.b_preshape,
        b_arm_tracking=args.b_arm_tracking,
        b_send_floor=args.b_send_floor,
        arm_tracking=args.arm_tracking,
        exclude_failed=args.exclude_failed,
        self_check=args.self_check,
    )
    states = [{"seed": t["seed"], "states": t["states"]} for t in tables]
    record = {"arm_b": settings, "b_separate_touching": args.b_separate_touching, "report": lines, "tables": states,
              "loop": summary}  # fmt: skip
    args.out.write_text(json.dumps(record, indent=1, default=str))


if __name__ == "__main__":
    main(sys.argv[1:])
