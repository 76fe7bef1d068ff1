"""Physics trials of a synthetic dataset's labels on the simulated Baxter: how often is a label right?

    .venv-sim/bin/python -m clients.baxter_sim.label_trials --dataset DIR --positives 200 --negatives 100 \\
        --seed 0 --out reports/synth/label_trials

The synthetic engine (``synth/``) labels a grasp positive from the geometry alone: an antipodal contact pair that
the gripper spans without touching anything (``synth/labels.py``). Here a random sample of its labels is executed
in the simulator the robot client uses (:mod:`clients.baxter_sim.scene`), as the robot would execute the service's
answer: top-down, the fingertips 2.5 cm below the top, close, lift, hold (:mod:`clients.baxter_sim.grasping`).

* **Which frames:** those of **one object whose solid is MuJoCo primitives** (the engine's boxes, cylinders,
  capsules, plates, sticks, rings and L-shapes: each frame's ``scene.json`` lists them, ``primitives``), so that the
  Baxter scene builds the same solid (robosuite's ``CompositeObject``, the same mass and friction). Meshes (the
  ``pybullet`` and ``robosuite`` sources) are left out: the Baxter scene cannot load them.
* **The object** stands where the engine settled it, turned as it was, moved across the table (not turned) so that
  its centre lies at :data:`TABLE_XY_M` (where both arms reach), and settles again on the Baxter table.
* **The grasp** is the label's own, in the world (``labels_world`` of ``scene.json``: the contacts' midpoint and
  closing axis, metres), moved with the object, in the robot's base frame: the executor takes its position and
  closing axis (and sets the height itself, as for the service's poses).
* **A trial's verdict** is the executor's: ``success`` (lifted ≥ 10 cm and held) or a failure cause. A reachable
  failure (not ``unreachable``) of a positive label is a false positive.

The summary (``summary.json``): label **precision** (positives lifted / positives tried, with its 95 % Wilson
interval), the share of negatives that lifted, and the **recall** those imply over the frames' labels
(TP / (TP + FN), the negatives' rate weighted by how many negatives the sampled frames hold per positive); tries the
arm could not reach are counted apart and left out of all three.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from clients.baxter_sim.objects import COMPOSITE, ObjectSpec, Piece
from clients.baxter_sim.scene import DEFAULT_FINGER_RANGES, FINGER_RANGES
from clients.robot_client import wilson_interval

#: Where (world x, y metres, the table's frame) an object's centre is put: the middle of the scene's reach.
TABLE_XY_M = (0.02, 0.0)
KINDS = ("positive", "negative")


@dataclass(frozen=True)
class LabelledFrame:
    """One frame's object (a composite of primitives), its settled pose in the engine's world (table z = 0), and its
    labels' grasps in that world: (n, 7) rows of midpoint (3), closing axis (3) and contact width, metres."""

    sample: str
    object_id: str
    spec: ObjectSpec
    position_m: NDArray[np.float64]
    quat_wxyz: NDArray[np.float64]
    grasps: dict[str, NDArray[np.float64]]


def read_frames(folder: Path) -> list[LabelledFrame]:
    """The frames of a synthetic dataset ``folder`` whose one object is made of primitives and whose labels carry
    their grasps in the world (see the module docstring), in sample order. Raises ``ValueError`` for a folder that
    is not a synthetic dataset."""
    description = folder / "dataset.json"
    if not description.is_file() or json.loads(description.read_text()).get("synthetic") is not True:
        raise ValueError(f"{folder} is not a synthetic dataset (no dataset.json saying synthetic: true)")
    frames = []
    for path in sorted(folder.glob("pcd*scene.json")):
        meta = json.loads(path.read_text())
        objects, world = meta.get("objects", []), meta.get("labels_world")
        if len(objects) != 1 or world is None or not objects[0].get("primitives"):
            continue
        entry = objects[0]
        pieces = tuple(
            Piece(p["kind"], tuple(p["size"]), tuple(p["pos"]), tuple(p["quat_wxyz"])) for p in entry["primitives"]
        )
        spec = ObjectSpec(COMPOSITE, pieces=pieces, mass_kg=float(entry["mass_kg"]), friction=float(entry["friction"]))
        grasps = {kind: np.asarray(world[f"{kind}s"], dtype=np.float64).reshape(-1, 7) for kind in KINDS}
        frames.append(
            LabelledFrame(
                sample=str(meta["sample"]),
                object_id=str(entry["object_id"]),
                spec=spec,
                position_m=np.asarray(entry["position_m"], dtype=np.float64),
                quat_wxyz=np.asarray(entry["quat_wxyz"], dtype=np.float64),
                grasps=grasps,
            )
        )
    return frames


def draw_labels(frames: list[LabelledFrame], positives: int, negatives: int, seed: int) -> list[tuple[int, str, int]]:
    """A seeded random sample, without replacement, of ``positives`` positive and ``negatives`` negative labels
    (fewer where the frames hold fewer): ``(frame index, kind, row)`` each, in the order they are tried."""
    rng = np.random.default_rng(seed)
    drawn: list[tuple[int, str, int]] = []
    for kind, count in zip(KINDS, (positives, negatives), strict=True):
        pool = [(f, kind, r) for f, frame in enumerate(frames) for r in range(len(frame.grasps[kind]))]
        picks = rng.choice(len(pool), size=min(count, len(pool)), replace=False) if pool else []
        drawn += [pool[int(i)] for i in picks]
    order = rng.permutation(len(drawn))
    return [drawn[int(i)] for i in order]


def placed(frame: LabelledFrame, row: NDArray[np.float64], table_top_z: float) -> tuple[NDArray, NDArray, NDArray]:
    """The object's world position on the Baxter table (its centre at :data:`TABLE_XY_M`, its height above the table
    as it was), and the label's grasp midpoint and unit closing axis moved with it (world metres)."""
    shift = np.array([TABLE_XY_M[0] - frame.position_m[0], TABLE_XY_M[1] - frame.position_m[1], table_top_z])
    axis = row[3:6] / np.linalg.norm(row[3:6])
    return frame.position_m + shift, row[:3] + shift, axis


def to_base(base_to_world: NDArray[np.float64], point_world: NDArray, axis_world: NDArray) -> SimpleNamespace:
    """A grasp in the robot's base frame, as the executor takes the service's pose: ``position_m`` and
    ``closing_axis``."""
    world_to_base = np.linalg.inv(base_to_world)
    position = world_to_base[:3, :3] @ point_world + world_to_base[:3, 3]
    return SimpleNamespace(position_m=position, closing_axis=world_to_base[:3, :3] @ axis_world)


def summarise(trials: list[dict[str, Any]], frames: list[LabelledFrame]) -> dict[str, Any]:
    """Precision, the negatives' lift rate and the implied recall (see the module docstring) of ``trials``."""
    reached = [t for t in trials if t["cause"] != "unreachable"]
    pos = [t for t in reached if t["label"] == "positive"]
    neg = [t for t in reached if t["label"] == "negative"]
    tp, fp_lifted = sum(t["cause"] == "success" for t in pos), sum(t["cause"] == "success" for t in neg)
    sampled = {t["sample"] for t in trials}
    held = {kind: sum(len(f.grasps[kind]) for f in frames if f.sample in sampled) for kind in KINDS}
    precision = tp / len(pos) if pos else None
    negative_lift = fp_lifted / len(neg) if neg else None
    recall = None
    if precision is not None and negative_lift is not None and held["positive"]:
        found = precision * held["positive"]
        missed = negative_lift * held["negative"]
        recall = found / (found + missed) if found + missed else None
    return {
        "trials": len(trials),
        "unreachable": len(trials) - len(reached),
        "positives_tried": len(pos),
        "positives_lifted": tp,
        "precision": precision,
        "precision_95ci_wilson": [round(v, 4) for v in wilson_interval(tp, len(pos))],
        "negatives_tried": len(neg),
        "negatives_lifted": fp_lifted,
        "negative_lift_rate": negative_lift,
        "negative_lift_rate_95ci_wilson": [round(v, 4) for v in wilson_interval(fp_lifted, len(neg))],
        "labels_in_sampled_frames": held,
        "recall_implied": recall,
        "failures_of_positives": {c: sum(t["cause"] == c for t in pos) for c in sorted({t["cause"] for t in pos})},
        "frames_sampled": len(sampled),
        "objects_sampled": len({t["object_id"] for t in trials}),
    }


def run_trials(
    dataset: Path,
    positives: int,
    negatives: int,
    seed: int,
    out: Path | None,
    finger_ranges: str = DEFAULT_FINGER_RANGES,
) -> dict[str, Any]:
    """Draw and execute the labels (see the module docstring), the fingers ranged as ``finger_ranges`` says; writes
    ``trials.jsonl`` (as it goes) and ``summary.json`` under ``out``; returns the summary."""
    from clients.baxter_sim.grasping import MAX_OPENING_M
    from clients.baxter_sim.scene import TABLE_TOP_Z, BaxterScene

    frames = read_frames(dataset)
    if not frames:
        raise SystemExit(f"{dataset}: no frame of one object made of primitives with its labels' world grasps")
    drawn = draw_labels(frames, positives, negatives, seed)
    trials: list[dict[str, Any]] = []
    log = None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        log = (out / "trials.jsonl").open("w")
    scene = BaxterScene(seed, finger_ranges=finger_ranges)
    started = time.perf_counter()
    try:
        for number, (index, kind, row) in enumerate(drawn):
            frame = frames[index]
            grasp = frame.grasps[kind][row]
            position, point, axis = placed(frame, grasp, TABLE_TOP_Z)
            scene.reset(seed * 100_000 + number, specs=(frame.spec,), poses_world=[(position, frame.quat_wxyz)])
            pose = to_base(scene.base_to_world(), point, axis)
            outcome = scene.execute(pose, min(float(grasp[6]) + 0.02, MAX_OPENING_M))
            trial = {
                "number": number,
                "sample": frame.sample,
                "object_id": frame.object_id,
                "label": kind,
                "row": row,
                "width_m": round(float(grasp[6]), 4),
                **{k: v for k, v in outcome.to_json().items() if k in ("cause", "detail", "lift_m", "arm")},
            }
            trials.append(trial)
            if log is not None:
                log.write(json.dumps(trial) + "\n")
                log.flush()
            print(f"{number + 1}/{len(drawn)} {frame.sample} {kind:8s} {trial['cause']:12s} {trial['detail']}",
                  file=sys.stderr, flush=True)  # fmt: skip
    finally:
        scene.close()
        if log is not None:
            log.close()
    summary = {
        "dataset": str(dataset),
        "seed": seed,
        "asked": {"positives": positives, "negatives": negatives},
        "frames_usable": len(frames),
        "wall_s": round(time.perf_counter() - started, 1),
        **summarise(trials, frames),
        "settings": {
            "table_xy_m": TABLE_XY_M,
            "opening": "contact width + 2 cm, at most the gripper's widest",
            "finger_ranges": finger_ranges,
        },
        "first_object_spec": asdict(frames[0].spec) if frames else None,
    }
    if out is not None:
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m clients.baxter_sim.label_trials", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--dataset", type=Path, required=True, help="a synthetic dataset folder (python -m synth)")
    parser.add_argument("--positives", type=int, default=200)
    parser.add_argument("--negatives", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument(
        "--finger-ranges",
        choices=FINGER_RANGES,
        default=DEFAULT_FINGER_RANGES,
        help="the simulated fingers' ranges (clients/baxter_sim/scene.py; default the scene's, joints); the "
        "committed label trials were made with robosuite's",
    )
    args = parser.parse_args(argv)
    if args.positives < 0 or args.negatives < 0:
        parser.error("--positives and --negatives must not be negative")
    try:
        summary = run_trials(args.dataset, args.positives, args.negatives, args.seed, args.out, args.finger_ranges)
    except ValueError as error:
        parser.error(str(error))
    shown = {k: summary[k] for k in ("positives_tried", "positives_lifted", "precision", "negatives_tried",
                                     "negatives_lifted", "recall_implied", "unreachable")}  # fmt: skip
    print(json.dumps(shown))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
