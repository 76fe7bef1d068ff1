"""Which frames two foreground configurations find differently, before any training is run on the change.

    python -m app.training.foreground_diff --dataset PATH [--dataset PATH …] --after '{"border_pieces": true}'
                                           [--before '{}'] [--out FILE.json]

A change to the automatic foreground (:mod:`app.core.foreground`) reaches a model through every frame whose
foreground it changes; a frame it leaves bit for bit alone (the primary mask, every object and the labels) trains
and detects as before. This lists, over the development images of the folders given (the locked-away objects stay
out), each frame that differs and its primary object's area under both, and counts the rest.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from app.core.foreground import Foreground, ForegroundConfig, find_foreground
from app.datasets.sample import GraspSample
from app.errors import GraspError, NoObjectFound
from app.training.samples import load_samples


def _found(sample: GraspSample, config: ForegroundConfig) -> Foreground | None:
    try:
        return find_foreground(sample.frame, config=config)
    except NoObjectFound:
        return None


def _same(a: Foreground | None, b: Foreground | None) -> bool:
    if a is None or b is None:
        return a is b
    labels_equal = (a.labels is None and b.labels is None) or (
        a.labels is not None and b.labels is not None and np.array_equal(a.labels, b.labels)
    )
    return np.array_equal(a.mask, b.mask) and np.array_equal(a.objects, b.objects) and labels_equal


def _area(found: Foreground | None) -> int | None:
    return None if found is None else int(found.mask.sum())


def foreground_diff(samples: Sequence[GraspSample], before: ForegroundConfig, after: ForegroundConfig) -> dict:
    """The frames of ``samples`` whose foreground differs between ``before`` and ``after`` (id, primary areas in
    pixels, ``None`` where no object is found), and how many are the same."""
    differ = []
    for sample in samples:
        a, b = _found(sample, before), _found(sample, after)
        if not _same(a, b):
            differ.append({"sample_id": sample.sample_id, "area_before_px": _area(a), "area_after_px": _area(b)})
    return {
        "before": repr(before),
        "after": repr(after),
        "frames": len(samples),
        "same": len(samples) - len(differ),
        "differ": differ,
    }


def _config(text: str) -> ForegroundConfig:
    return ForegroundConfig(**json.loads(text))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m app.training.foreground_diff", description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, action="append", required=True, help="dataset folder (repeatable)")
    parser.add_argument("--before", default="{}", help="ForegroundConfig fields as JSON (default: the defaults)")
    parser.add_argument("--after", required=True, help="ForegroundConfig fields as JSON")
    parser.add_argument("--out", type=Path, help="write the result here as JSON too")
    args = parser.parse_args(argv)
    try:
        before, after = _config(args.before), _config(args.after)
        result = foreground_diff(load_samples(args.dataset), before, after)
    except (GraspError, TypeError, ValueError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    text = json.dumps(result, indent=2)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
