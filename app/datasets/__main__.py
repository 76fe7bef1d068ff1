"""Inspect a dataset: ``python -m app.datasets summary PATH`` and ``python -m app.datasets render PATH OUT_DIR``."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from itertools import islice
from pathlib import Path

from app.datasets.opening import open_dataset
from app.datasets.render import write_overlay
from app.datasets.summary import summarise
from app.errors import GraspError


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m app.datasets", description=__doc__)
    parser.add_argument("--kind", choices=["auto", "cornell", "jacquard"], default="auto")
    commands = parser.add_subparsers(dest="command", required=True)
    summary = commands.add_parser("summary", help="print counts (images, rectangles, depth range)")
    summary.add_argument("path", type=Path)
    summary.add_argument("--json", action="store_true", help="print JSON instead of text")
    render = commands.add_parser("render", help="write PNG overlays of the labelled rectangles")
    render.add_argument("path", type=Path)
    render.add_argument("out_dir", type=Path)
    render.add_argument("--limit", type=int, default=None, help="render only the first N samples")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status."""
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(message)s")
    try:
        dataset = open_dataset(args.path, args.kind)
        if args.command == "summary":
            summary = summarise(dataset)
            print(json.dumps(summary.as_dict(), indent=2) if args.json else summary.as_text())
        else:
            count = 0
            for sample in islice(dataset, args.limit):
                write_overlay(sample, args.out_dir)
                count += 1
            print(f"wrote {count} overlays to {args.out_dir} (closing edges red, jaw edges green)")
    except GraspError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
