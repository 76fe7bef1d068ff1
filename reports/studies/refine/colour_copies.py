"""Probe (rule: ``colour_copies_rule.md``): colour-permuted copies of the Cornell training frames as stand-in objects.

    .venv/bin/python reports/studies/refine/colour_copies.py SEED

The folds of caches c0–c2 (Cornell + Jacquard development images, 5 object-wise folds), the shipped recipe with
``seed`` SEED, each fold's training set joined by one copy of every Cornell training frame with its RGB channels
(and its background image's, if any) permuted by one of the five non-identity permutations, drawn per frame. The
copy keeps its rectangles and object and gets its own sample id. Held-out outcomes (Cornell and Jacquard, detection
as served) go to ``colour_copies/s{SEED}.json`` after every fold; a stopped run resumes. ``--score`` prints the
totals of every seed's file against c0–c2's.
"""

from __future__ import annotations

import itertools
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from folders import dataset_folders  # this folder's, on sys.path as the script's own
from learning_curve import held_out_outcomes

from app.datasets.sample import GraspSample
from app.training.samples import fold_of_samples, load_samples

HERE = Path(__file__).parent
OUT = HERE / "colour_copies"
PERMUTATIONS = [p for p in itertools.permutations(range(3)) if p != (0, 1, 2)]


def colour_copy(sample: GraspSample, permutation: tuple[int, ...]) -> GraspSample:
    """The sample with its colour channels permuted, under a sample id of its own."""
    frame = sample.frame
    background = None if frame.background_rgb is None else np.ascontiguousarray(frame.background_rgb[..., permutation])
    copied = replace(frame, rgb=np.ascontiguousarray(frame.rgb[..., permutation]), background_rgb=background)
    suffix = "".join(str(c) for c in permutation)
    return replace(sample, frame=copied, sample_id=f"{sample.sample_id}-rgb{suffix}")


def run(seed: int) -> None:
    samples = load_samples(dataset_folders())
    assignment = fold_of_samples(samples, 5, "object")
    OUT.mkdir(exist_ok=True)
    path = OUT / f"s{seed}.json"
    done: dict[str, list[dict]] = json.loads(path.read_text()) if path.exists() else {}
    for fold in range(5):
        if str(fold) in done:
            continue
        started = time.perf_counter()
        train = [s for s, f in zip(samples, assignment, strict=True) if f != fold]
        rng = np.random.default_rng([seed, fold])
        copies = [
            colour_copy(s, PERMUTATIONS[rng.integers(len(PERMUTATIONS))]) for s in train if s.dataset == "cornell"
        ]
        test = [s for s, f in zip(samples, assignment, strict=True) if f == fold]
        done[str(fold)] = held_out_outcomes(train + copies, test, seed)
        path.write_text(json.dumps(done, indent=1))
        right = sum(o["correct"] for o in done[str(fold)])
        print(
            f"s{seed} fold {fold}: {right}/{len(test)}, {len(copies)} copies beside {len(train)} frames,",
            f"{time.perf_counter() - started:.1f} s",
            flush=True,
        )


def score() -> None:
    totals: dict[str, np.ndarray] = {}
    for path in sorted(OUT.glob("s*.json")):
        seed = int(path.stem.removeprefix("s"))
        outcomes = [o for fold in json.loads(path.read_text()).values() for o in fold]
        cached = json.loads((HERE / "outcomes" / f"c{seed}_per_opening.json").read_text())
        for name, rows in (("copies", outcomes), ("caches", cached)):
            cornell = [o["correct"] for o in rows if o["sample_id"].startswith("pcd")]
            jacquard = [o["correct"] for o in rows if not o["sample_id"].startswith("pcd")]
            counts = np.array([sum(cornell), len(cornell), sum(jacquard), len(jacquard)])
            totals[name] = totals.get(name, 0) + counts
            print(f"seed {seed} {name}: Cornell {counts[0]}/{counts[1]}, Jacquard {counts[2]}/{counts[3]}")
    for name, counts in totals.items():
        print(f"all seeds {name}: Cornell {counts[0]}/{counts[1]}, Jacquard {counts[2]}/{counts[3]}")


if __name__ == "__main__":
    score() if sys.argv[1] == "--score" else run(int(sys.argv[1]))
