"""The training job: ``python -m app.training --dataset PATH [--dataset PATH …] [--config FILE] [--store DIR]``.

Reads the datasets (Cornell or Jacquard folders, told apart automatically), brings every frame to the canonical
scale, builds labelled and mined rectangles (and their mirror images), extracts features, selects features, fits
the weighted forest and the first-step scorer, runs the search round, chooses the ranking weight and fits the
probability calibration out of fold (:mod:`app.training.ranking_oof`), cross-validates the recipe per rectangle
(``--cv detection`` measures top-1 detection instead, ``--no-cv`` skips it), and publishes a new version to the
model store. Every image is used, the locked-away objects of :mod:`app.training.lockbox` included, unless
``--development`` leaves them out. Exit status 2 on a bad dataset, config or store.
"""

from __future__ import annotations

import argparse
import logging
import sys
import tomllib  # for its error type
from collections.abc import Sequence
from pathlib import Path

from app.errors import GraspError
from app.training.allocator import keep_freed_memory
from app.training.backend import parallel_backend
from app.training.pipeline import train_and_publish
from app.training.train import TrainingConfig


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m app.training", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--dataset", type=Path, action="append", required=True, help="Cornell- or Jacquard-format folder (repeatable)"
    )
    parser.add_argument(
        "--execution-trials",
        type=Path,
        action="append",
        default=[],
        help="a folder of a robot's trials spread over a model's top 20 (python -m clients.baxter_sim.collect "
        "--pick spread; repeatable): the execution stage is fitted on them, not the forest",
    )
    parser.add_argument("--development", action="store_true", help="leave the locked-away objects out")
    parser.add_argument("--config", type=Path, help="training config, JSON or TOML (see TrainingConfig)")
    parser.add_argument("--store", type=Path, default=Path("model_store"))
    parser.add_argument("--name", default="grasp-forest")
    parser.add_argument("--seed", type=int)
    parser.add_argument(
        "--cv",
        choices=["detection", "rectangles", "none"],
        default="rectangles",
        help="detection: top-1 detection on held-out images (each fold trains the whole recipe; the figure /train "
        "jobs report); rectangles: the forest's per-rectangle classification (quick); none: skip it",
    )
    parser.add_argument("--no-cv", action="store_true", help="skip the cross-validation (the same as --cv none)")
    parser.add_argument("--cv-split", choices=["image", "object", "auto"], default="image")
    parser.add_argument("--no-activate", action="store_true", help="publish without making it the latest")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument(
        "--scheduler", help="run the parallel work on this Dask scheduler (tcp://host:8786); default: this machine"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    try:
        config = TrainingConfig.from_file(args.config, args.seed)
    except (OSError, ValueError, TypeError, tomllib.TOMLDecodeError) as error:
        print(f"error: bad config {args.config}: {error}", file=sys.stderr)
        return 2
    try:
        with parallel_backend(args.scheduler):
            result = train_and_publish(
                args.dataset,
                config,
                store=args.store,
                name=args.name,
                activate=not args.no_activate,
                development=args.development,
                cv=None if args.no_cv or args.cv == "none" else args.cv,
                cv_split=args.cv_split,
                progress=not args.quiet,
                extra_metadata={"parallel_backend": f"dask {args.scheduler}" if args.scheduler else "local"},
                execution_trials=args.execution_trials,
            )
    except GraspError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    published = result.published
    cv_s = result.cross_validation["seconds"] if result.cross_validation else 0.0
    print(
        f"published {args.name} {published.version} to {args.store}: {published.model.selected_columns.size} "
        f"features; {result.train_s + result.publish_s:.1f} s from reading the files to the published version "
        f"without CV (CV {cv_s:.1f} s, {result.total_s:.1f} s in all)"
    )
    return 0


if __name__ == "__main__":
    keep_freed_memory()  # a training process, not a caller of main() (app.training.allocator)
    raise SystemExit(main())
