"""``python -m synth --frames N --out DIR [--seed S] [--objects DIR] [--scheduler tcp://…]``: a labelled synthetic
RGB-D grasp dataset in Cornell's layout (:mod:`synth.writer`). A bad argument or object folder is refused with a
message naming it (exit status 2); the run's summary (counts, seconds, peak memory) is printed as one JSON line."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

from synth.camera import PRESETS
from synth.collision import GripperGeometry
from synth.labels import LabelSettings
from synth.library import SOURCES, LibraryError, ObjectLibrary
from synth.settings import CAMERA_WEIGHTS, EngineSettings


def _names(text: str) -> tuple[str, ...]:
    return tuple(t.strip() for t in text.split(",") if t.strip())


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m synth", description=__doc__.split("\n\n")[0])
    p.add_argument("--frames", type=int, required=True, help="how many frames (N)")
    p.add_argument("--out", type=Path, required=True, help="the dataset folder to write (new or empty)")
    p.add_argument("--seed", type=int, default=0, help="the run's seed; frame k is drawn from (seed, k)")
    p.add_argument("--start", type=int, default=0, help="the first frame's index k (frames k … k+N-1)")
    p.add_argument("--first-number", type=int, default=100000, help="frame k is sample pcd<first-number + k>")
    p.add_argument("--name", default="synth", help="the dataset's name in dataset.json (lower case, at most 40)")
    p.add_argument("--objects", type=Path, help="a folder of your own .obj/.stl meshes (adds the 'user' source)")
    p.add_argument("--sources", type=_names, help=f"object sources, comma-separated, of {', '.join(SOURCES)} "
                   "(default: shapes,pybullet,robosuite, and user with --objects)")  # fmt: skip
    p.add_argument("--cameras", type=_names, default=tuple(CAMERA_WEIGHTS),
                   help=f"camera presets, comma-separated, of {', '.join(PRESETS)}")  # fmt: skip
    p.add_argument("--gripper", default="rethink_electric", choices=sorted(GripperGeometry.PRESETS))
    p.add_argument("--jaw-m", type=float, default=LabelSettings.jaw_m, help="rectangles' jaw length, metres")
    p.add_argument("--margin-m", type=float, default=LabelSettings.margin_m,
                   help="opening = contact width + this, metres (at most the gripper's widest)")  # fmt: skip
    p.add_argument(
        "--executor",
        choices=["top_down"],
        default=None,
        help="label for a robot's grasping policy: top_down, the simulated Baxter's (fully open, closing "
        "2.5 cm under the top); default: any height, open to the label's opening",
    )
    p.add_argument("--max-lever-m", type=float, default=None,
                   help="label as negative a pair whose closing axis passes farther than this (metres) from the "
                   "object's centre of mass (default: not judged)")  # fmt: skip
    p.add_argument("--pad-edge-margin-m", type=float, default=LabelSettings.pad_edge_margin_m,
                   help="with --executor top_down: leave out pairs nearer than this (metres) to the "
                   "fingertips")  # fmt: skip
    p.add_argument("--samples", type=int, default=LabelSettings.samples_per_object,
                   help="surface samples per object for contact pairs")  # fmt: skip
    p.add_argument("--min-objects", type=int, default=1)
    p.add_argument("--max-objects", type=int, default=3)
    p.add_argument("--workers", type=int, default=1, help="local worker processes")
    p.add_argument("--scheduler", help="a Dask scheduler's address (tcp://host:port) to spread the frames over")
    p.add_argument("--overwrite", action="store_true", help="replace a synthetic dataset already in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def settings_from(args: argparse.Namespace) -> EngineSettings:
    sources = args.sources or ("shapes", "pybullet", "robosuite", *(("user",) if args.objects else ()))
    unknown = [c for c in args.cameras if c not in PRESETS]
    if unknown:
        raise ValueError(f"--cameras: unknown presets {unknown}; known: {', '.join(PRESETS)}")
    weights = tuple(CAMERA_WEIGHTS.get(c, 0.25) for c in args.cameras)
    labels = replace(
        LabelSettings(), jaw_m=args.jaw_m, margin_m=args.margin_m, samples_per_object=args.samples,
        executor=args.executor, max_lever_m=args.max_lever_m, pad_edge_margin_m=args.pad_edge_margin_m,
    )  # fmt: skip
    return EngineSettings(
        seed=args.seed,
        first_number=args.first_number,
        name=args.name,
        sources=tuple(sources),
        user_objects=str(args.objects.resolve()) if args.objects else None,
        objects_per_frame=(args.min_objects, args.max_objects),
        cameras=tuple(args.cameras),
        camera_weights=weights,
        gripper=args.gripper,
        labels=labels,
    )


def main(argv: list[str] | None = None) -> int:
    p = parser()
    args = p.parse_args(argv)
    if args.workers < 1:
        p.error(f"--workers must be at least 1, got {args.workers}")
    if args.scheduler and args.workers != 1:
        p.error("--scheduler and --workers exclude each other (the cluster has its own workers)")
    if args.scheduler and "://" not in args.scheduler:
        p.error(f"--scheduler must be an address such as tcp://host:8786, got {args.scheduler!r}")
    if args.seed < 0 or args.first_number < 0:
        p.error("--seed and --first-number must not be negative")
    try:
        settings = settings_from(args)
        ObjectLibrary(settings.sources, args.objects)  # a bad --objects folder is refused before MuJoCo loads
        from synth.run import generate

        summary = generate(
            settings, args.frames, args.out, start=args.start, workers=args.workers, scheduler=args.scheduler,
            overwrite=args.overwrite, progress=not args.quiet,
        )  # fmt: skip
    except (LibraryError, ValueError) as error:
        p.error(str(error))
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
