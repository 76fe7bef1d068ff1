"""Grasps that no one drew: the simulated Baxter tries the service's rectangles and the outcomes become a dataset.

``python -m clients.baxter_sim.collect --spawn-service --seed 2000 --episodes 60 --tries 5 --out DIR`` (or
``--service URL``). Per seed: reset, capture, ``POST /grasp`` for the top :data:`ASKED` rectangles, then up to
``--tries`` of them, each unlike those before it (:func:`distinct`), are executed one at a time: with ``--pick
best`` (the default) the best ones, the forest's training data; with ``--pick spread`` the best and the rest drawn
at random (seeded by the seed) from all 20, centred and off-centre, narrow and wide, which is what the execution
stage (:mod:`app.core.execution_ranking`) learns from (``execution_trials: true`` in ``dataset.json``). Each is
executed from the same freshly reset scene, *as the service would execute it*: at the re-centred rectangle the
service answers beside it (its ``recentred``: moved along its closing axis onto the object's middle; the rectangle
itself from a service that gives none), closing along its axis, the gripper fully open
(:func:`clients.grasp_selection.as_drawn`), not the robot's own choice, so the label belongs to the rectangle the
service ranked. What the simulator judged (:mod:`clients.baxter_sim.grasping`) labels that rectangle: lifted and
held → ``cpos``, anything else → ``cneg``.

The folder is in the project's Cornell layout, which ``python -m app.training --dataset DIR`` reads as it is:

* ``pcdSSSSr.png`` (the head camera's RGB), ``pcdSSSSd.tiff`` (float32 camera **z** in metres, NaN where none),
  ``pcdSSSScpos.txt`` / ``pcdSSSScneg.txt`` (four ``x y`` corner lines per rectangle, Cornell order), where
  ``SSSS`` is the seed;
* ``dataset.json``: the name ``baxter-sim``, the intrinsics, ``depth_kind: z``, ``trial_labels: true`` (the
  training job then learns the forest from them, not the search's sizes or its ranking study), and how the trials
  were made;
* ``objects.csv``: the object each frame shows: a mesh object (milk, bread, …) is the same object at every seed,
  so its id is its kind; a box or cylinder has its own size and colour per seed, so its id is ``kind-seed``;
* ``pcdSSSS.json``: the episode's trials (each rectangle, its rank and probability, the outcome).

**On a cluttered table** (``--objects-per-scene N``, 2–4: the robot client's tables,
:mod:`clients.baxter_sim.clutter`) each seed is a table of N objects, the request searches them all
(``max_objects`` N) and the rectangles are those of the object the service answers for, as its top-1 chooses from
them; a try is lifted when any object was lifted and held. Its record's ``spec`` is the table (``kind`` ``table``,
every object's spec), and its object id ``table-SSSS``. These are execution trials only (with ``--pick spread``):
the clutter's frames are not the forest's data.

Sample ids must not meet Cornell's (``pcd0100``–``pcd1034`` in the full dataset), so seeds start at
:data:`MIN_SEED`; this also keeps the evaluation seeds (0–29) and the robot side's tuning seeds (1000–1199;
1100–1199 from 2026-12-25) out of every collection. A folder is resumable: a seed whose sidecar exists is
skipped, and the index files are rewritten after each seed (so two runs on disjoint seeds may share a folder).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from tqdm import tqdm

from clients.baxter_sim.objects import MAX_OBJECTS_PER_SCENE
from clients.baxter_sim.scene import DEFAULT_FINGER_RANGES, FINGER_RANGES
from clients.errors import GraspClientError
from clients.grasp_client import GraspClient, RetryPolicy
from clients.grasp_results import Grasp, GraspResult
from clients.grasp_selection import TableView, as_drawn
from clients.robot_client import GRIPPER, sim_gripper

#: Seeds below this would name samples as Cornell's own (pcd0100–pcd1034) and include the tuning seeds.
MIN_SEED = 1200
MAX_SEED = 9999  # four digits, as Cornell's sample names have
#: Rectangles asked for; the tried ones are picked from these.
ASKED = 20
#: Two rectangles closer than this (pixels, centres) and this (degrees, closing axes) are one grasp.
SAME_CENTRE_PX = 8.0
SAME_ANGLE_DEG = 20.0
DATASET_NAME = "baxter-sim"


@dataclass(frozen=True)
class Trial:
    """One rectangle the robot tried: its ``rank`` among the service's answers and what happened."""

    rank: int
    grasp: Grasp
    cause: str
    outcome: dict[str, Any]

    @property
    def lifted(self) -> bool:
        return self.cause == "success"

    def to_json(self) -> dict[str, Any]:
        g = self.grasp
        return {
            "rank": self.rank,
            "x": g.x,
            "y": g.y,
            "angle_rad": g.angle_rad,
            "opening_px": g.opening_px,
            "jaw_px": g.jaw_px,
            "corners": np.round(g.corners, 3).tolist(),
            "probability": g.probability,
            "ranking_score": g.ranking_score,
            "checks": None if g.checks is None else dict(g.checks),
            "cause": self.cause,
            "outcome": self.outcome,
        }


def _axis_gap_deg(a_rad: float, b_rad: float) -> float:
    """The angle between two closing axes (undirected), degrees in [0, 90]."""
    gap = abs(math.degrees(a_rad - b_rad)) % 180.0
    return min(gap, 180.0 - gap)


def distinct(grasps: Sequence[Grasp], tries: int) -> list[int]:
    """Indices of up to ``tries`` rectangles, in rank order, none within :data:`SAME_CENTRE_PX` and
    :data:`SAME_ANGLE_DEG` of one taken before it: the service's top few are often one grasp nudged."""
    taken: list[int] = []
    for index, grasp in enumerate(grasps):
        if len(taken) == tries:
            break
        if all(
            math.hypot(grasp.x - grasps[t].x, grasp.y - grasps[t].y) > SAME_CENTRE_PX
            or _axis_gap_deg(grasp.angle_rad, grasps[t].angle_rad) > SAME_ANGLE_DEG
            for t in taken
        ):
            taken.append(index)
    return taken


def spread(grasps: Sequence[Grasp], tries: int, seed: int) -> list[int]:
    """The best rectangle and ``tries - 1`` more drawn at random from the other distinct ones of all
    :data:`ASKED` (seeded by ``seed``), in rank order: the tries span the service's top 20, so that what is
    measured of them (the checks) varies as it does among the candidates a ranking chooses from."""
    pool = distinct(grasps, len(grasps))
    if len(pool) <= tries:
        return pool
    rng = np.random.default_rng(seed)
    drawn = rng.choice(np.asarray(pool[1:]), size=tries - 1, replace=False)
    return sorted([pool[0], *(int(i) for i in drawn)])


PICKS = ("best", "spread")


#: The kind of a cluttered table's record.
TABLE = "table"


@dataclass(frozen=True)
class TableSpec:
    """A cluttered table's objects, as one record's ``spec``."""

    objects: tuple[Any, ...]
    kind: str = TABLE

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind, "objects": [o.to_json() for o in self.objects]}


def object_id(spec: Any, seed: int) -> str:
    """A mesh object is one object at every seed; a primitive is drawn anew (size, colour) each time, and so is a
    table."""
    kind = str(getattr(spec, "kind", "unknown"))
    return kind if getattr(spec, "size", None) is None and kind != TABLE else f"{kind}-{seed}"


def try_rectangles(
    scene: Any, seed: int, capture: Any, result: GraspResult, tries: int, pick: str = "best"
) -> list[Trial]:
    """Execute the chosen rectangles (:func:`distinct` or :func:`spread`, by ``pick``) one by one, each from the
    scene reset to ``seed``."""
    _, depth_m, intrinsics, camera_to_base = capture
    view = TableView.from_capture(depth_m, intrinsics, camera_to_base)
    ranks = spread(result.grasps, tries, seed) if pick == "spread" else distinct(result.grasps, tries)
    trials = []
    for rank in ranks:
        grasp = result.grasps[rank]
        pose = as_drawn(view, grasp.executed)
        if pose is None:
            trials.append(Trial(rank, grasp, "no_depth", {"detail": "no depth at the rectangle's centre"}))
            continue
        scene.reset(seed)
        outcome = scene.execute(pose, pose.opening_m)
        trials.append(Trial(rank, grasp, str(outcome.cause), outcome.to_json()))
    return trials


def _cornell_lines(trials: Sequence[Trial]) -> str:
    return "".join(f"{x:.3f} {y:.3f}\r\n" for t in trials for x, y in t.grasp.corners)


def _write_atomically(path: Path, data: bytes) -> None:
    partial = path.with_name(f".{path.name}.{os.getpid()}.part")
    partial.write_bytes(data)
    partial.replace(path)


def write_sample(out: Path, seed: int, capture: Any, spec: Any, trials: Sequence[Trial], asked: dict) -> None:
    """The seed's frame, depth, labelled rectangles and trial record (the sidecar last: it marks the seed done)."""
    rgb, depth_m, _, _ = capture
    name = f"pcd{seed:04d}"
    ok, png = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
    depth = np.where(np.asarray(depth_m) > 0, depth_m, np.nan).astype(np.float32)
    ok_depth, tiff = cv2.imencode(".tiff", depth)
    if not (ok and ok_depth):
        raise RuntimeError(f"seed {seed}: OpenCV could not encode the frame")
    _write_atomically(out / f"{name}r.png", png.tobytes())
    _write_atomically(out / f"{name}d.tiff", tiff.tobytes())
    _write_atomically(out / f"{name}cpos.txt", _cornell_lines([t for t in trials if t.lifted]).encode("ascii"))
    _write_atomically(out / f"{name}cneg.txt", _cornell_lines([t for t in trials if not t.lifted]).encode("ascii"))
    record = {
        "seed": seed,
        "object": object_id(spec, seed),
        "spec": spec.to_json() if hasattr(spec, "to_json") else {"kind": str(getattr(spec, "kind", "unknown"))},
        "asked": asked,
        "trials": [t.to_json() for t in trials],
    }
    _write_atomically(out / f"{name}.json", (json.dumps(record, indent=1) + "\n").encode("utf-8"))


def done_seeds(out: Path) -> set[int]:
    return {int(p.stem[3:]) for p in out.glob("pcd[0-9][0-9][0-9][0-9].json")}


def write_index(
    out: Path, intrinsics: Sequence[float], provenance: dict[str, Any], *, execution_trials: bool = False
) -> dict[str, Any]:
    """``dataset.json`` and ``objects.csv`` from every sidecar in ``out``; returns the counts written."""
    records = [json.loads(p.read_text()) for p in sorted(out.glob("pcd[0-9][0-9][0-9][0-9].json"))]
    rows = io.StringIO()
    writer = csv.writer(rows, lineterminator="\n")
    writer.writerow(["sample", "object"])
    for record in records:
        writer.writerow([f"pcd{record['seed']:04d}", record["object"]])
    _write_atomically(out / "objects.csv", rows.getvalue().encode("utf-8"))
    by_kind: dict[str, dict[str, int]] = {}
    for record in records:
        entry = by_kind.setdefault(record["spec"]["kind"], {"frames": 0, "tried": 0, "lifted": 0})
        entry["frames"] += 1
        entry["tried"] += len(record["trials"])
        entry["lifted"] += sum(t["cause"] == "success" for t in record["trials"])
    counts = {
        "frames": len(records),
        "frames_with_a_lift": sum(any(t["cause"] == "success" for t in r["trials"]) for r in records),
        "tried": sum(v["tried"] for v in by_kind.values()),
        "lifted": sum(v["lifted"] for v in by_kind.values()),
        "by_kind": dict(sorted(by_kind.items())),
    }
    fx, fy, cx, cy = (float(v) for v in intrinsics)
    description = {
        "name": DATASET_NAME,
        "format": "cornell",
        "intrinsics": {"fx": fx, "fy": fy, "cx": cx, "cy": cy},
        "depth_kind": "z",
        # Labelled by outcome, only what was tried, sized as the service drew them: the training job learns the
        # forest from them but not the search's sizes or its ranking study (app/datasets/sample.py).
        "trial_labels": True,
        # Tries spread over the top 20 (--pick spread): the execution stage's data, not the forest's.
        **({"execution_trials": True} if execution_trials else {}),
        "made_by": "python -m clients.baxter_sim.collect",
        **provenance,
        "seeds": sorted(r["seed"] for r in records),
        "counts": counts,
    }
    _write_atomically(out / "dataset.json", (json.dumps(description, indent=2) + "\n").encode("utf-8"))
    return counts


def collect(
    scene: Any,
    client: GraspClient,
    seeds: Sequence[int],
    out: Path,
    *,
    tries: int,
    provenance: dict[str, Any],
    pick: str = "best",
    gripper: str = GRIPPER,
    objects_per_scene: int = 1,
    separate_touching: bool = False,
) -> dict[str, Any]:
    """Try ``tries`` rectangles per seed, picked by ``pick`` (skipping seeds already in ``out``) and write the
    dataset; returns the folder's counts (:func:`write_index`), ``{}`` when it holds no frame. ``gripper``: the
    preset name or JSON each request sends; ``objects_per_scene`` above 1: ``scene`` is a cluttered table of that
    many objects (see the module docstring); ``separate_touching``: each request asks the service to split the
    objects that touch (as ``clients.robot_client --separate-touching`` does)."""
    check_seeds(seeds)
    out.mkdir(parents=True, exist_ok=True)
    skipped = done_seeds(out)
    intrinsics = None
    counts: dict[str, Any] = {}
    with tqdm([s for s in seeds if s not in skipped], unit="seed", file=sys.stderr) as bar:
        for seed in bar:
            start = time.perf_counter()
            spec = scene.reset(seed)
            if objects_per_scene > 1:
                spec = TableSpec(tuple(scene.object_specs))
            capture = scene.capture()
            intrinsics = capture[2]
            several = objects_per_scene if objects_per_scene > 1 else None  # (one: the request as it always was)
            try:
                result = client.grasp(
                    capture[0],
                    capture[1],
                    capture[2],
                    camera_to_base=capture[3],
                    gripper=gripper,
                    top_k=ASKED,
                    max_objects=several,
                    separate_touching=separate_touching,
                )
            except GraspClientError as error:  # no object, or the service failed: this seed has nothing to label
                tqdm.write(f"seed {seed}: no rectangles ({error})")
                continue
            trials = try_rectangles(scene, seed, capture, result, tries, pick)
            asked = {"top_k": ASKED, "model": result.model, "model_version": result.model_version}
            write_sample(out, seed, capture, spec, trials, asked)
            counts = write_index(out, intrinsics, provenance, execution_trials=pick == "spread")
            lifted = sum(t.lifted for t in trials)
            tqdm.write(
                f"seed {seed} {getattr(spec, 'kind', '?'):8s} {lifted}/{len(trials)} lifted "
                f"({', '.join(t.cause for t in trials)}) {time.perf_counter() - start:.0f} s"
            )
            bar.set_postfix(lifted=f"{counts['lifted']}/{counts['tried']}")
    if not counts and (out / "dataset.json").is_file():  # every seed was done already: the folder's counts
        counts = json.loads((out / "dataset.json").read_text())["counts"]
    return counts


def check_seeds(seeds: Sequence[int]) -> None:
    outside = [s for s in seeds if not MIN_SEED <= s <= MAX_SEED]
    if outside:
        raise ValueError(
            f"collection seeds must be {MIN_SEED}–{MAX_SEED} (sample names pcdSSSS apart from Cornell's, and the "
            f"evaluation and tuning seeds kept out), got {outside[:5]}"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m clients.baxter_sim.collect", description=__doc__.split("\n")[0])
    parser.add_argument("--service", default="http://127.0.0.1:8000", help="the grasp service's base URL")
    parser.add_argument("--spawn-service", action="store_true", help="start the service on the default model")
    parser.add_argument("--seed", type=int, default=2000, help=f"the first seed (at least {MIN_SEED})")
    parser.add_argument("--episodes", type=int, default=60)
    parser.add_argument("--tries", type=int, default=5, help="rectangles executed per seed")
    parser.add_argument(
        "--pick", choices=PICKS, default="best", help="which rectangles to try: the best, or spread over the top 20"
    )
    parser.add_argument("--out", type=Path, required=True, help="the dataset folder (created, or resumed)")
    parser.add_argument("--api-key", default=None)
    parser.add_argument(
        "--objects-per-scene",
        type=int,
        default=1,
        choices=range(1, MAX_OBJECTS_PER_SCENE + 1),
        metavar="N",
        help=f"1 (default): one object a seed; 2..{MAX_OBJECTS_PER_SCENE}: a cluttered table of N (with --pick spread)",
    )
    parser.add_argument(
        "--gripper",
        default=None,
        help="the gripper each request sends: a preset (e.g. rethink_electric, as the forest's trials were made) or "
        "the service's JSON; default the robot client's, the simulated fingers' true span (under --finger-ranges)",
    )
    parser.add_argument("--separate-touching", action="store_true", help="ask the service to split objects that touch")
    parser.add_argument(
        "--finger-ranges",
        choices=FINGER_RANGES,
        default=DEFAULT_FINGER_RANGES,
        help="the simulated fingers' actuator ranges, as the robot client takes them (clients/baxter_sim/scene.py); "
        "the default model's tries were made with robosuite's",
    )
    args = parser.parse_args(argv)
    args.gripper = args.gripper or sim_gripper(args.finger_ranges)
    seeds = list(range(args.seed, args.seed + args.episodes))
    try:
        check_seeds(seeds)
    except ValueError as error:
        parser.error(str(error))
    if args.tries < 1:
        parser.error("--tries must be at least 1")
    if args.objects_per_scene > 1 and args.pick != "spread":
        parser.error("a cluttered table's tries are execution trials: --objects-per-scene needs --pick spread")

    from clients.baxter_sim.scene import BaxterScene  # robosuite: only in the sim's venv
    from clients.robot_client import client_model, spawned_service

    with spawned_service() if args.spawn_service else contextlib.nullcontext(args.service) as url:
        model = client_model(url, args.api_key)
        client = GraspClient(url, api_key=args.api_key, timeout=60.0, retry=RetryPolicy(attempts=3))
        if args.pick == "spread" and model.get("serving"):  # the stage is fitted against this model's scores
            name, version = str(model["serving"]).split("/", 1)
            model["model_fingerprint"] = client.model_metadata(name, version).get("model_fingerprint")
        provenance = {
            "tries_per_seed": args.tries,
            "pick": args.pick,
            "asked_top_k": ASKED,
            "gripper": args.gripper,
            "finger_ranges": args.finger_ranges,
            "separate_touching": args.separate_touching,
            "service": model,
            **({"objects_per_scene": args.objects_per_scene} if args.objects_per_scene > 1 else {}),
        }
        scene = BaxterScene(seeds[0], objects_per_scene=args.objects_per_scene, finger_ranges=args.finger_ranges)
        try:
            counts = collect(
                scene,
                client,
                seeds,
                args.out,
                tries=args.tries,
                provenance=provenance,
                pick=args.pick,
                gripper=args.gripper,
                objects_per_scene=args.objects_per_scene,
                separate_touching=args.separate_touching,
            )
        finally:
            scene.close()
            client.close()
    if counts:
        print(
            f"{counts['frames']} frames in {args.out}; {counts['lifted']}/{counts['tried']} tried rectangles lifted; "
            f"{counts['frames_with_a_lift']} frames with at least one (the ones training reads)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
