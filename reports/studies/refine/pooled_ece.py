"""Exploration: the best grasp's ECE over several seeds' held-out outcomes pooled, with its spread over objects.

    .venv/bin/python reports/studies/refine/pooled_ece.py [--plot PNG] OUTCOMES_JSON [OUTCOMES_JSON ...]

Each file is a list of ``{"sample_id", "correct", "probability"}`` (``stratified.py``'s per-image outcomes of one
cache and variant; ``refine/outcomes/``). Only the Cornell and Jacquard images count (a robot's trials label only
the rectangles it tried). Pooling seeds gives each image several predictions, from models of different seeds, so
the binned ECE is less noisy than one seed's 77; but the images are the same 77 of 19 objects, so the spread is
found by resampling whole objects with all their seeds' predictions together (``app.training.reliability``), beside
the ECE a perfectly calibrated predictor with the same probabilities would show by chance. Prints JSON; with
``--plot``, also draws the pooled reliability diagram there.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from folders import dataset_folders  # this folder's, on sys.path as the script's own

from app.training.reliability import calibrated_ece, ece_interval, plot_reliability, reliability
from app.training.samples import load_samples


def main(paths: list[Path], plot: Path | None = None) -> None:
    objects = {s.sample_id: s.object_id or s.sample_id for s in load_samples(dataset_folders()[:3])}
    rows = [row for path in paths for row in json.loads(path.read_text()) if row["sample_id"] in objects]
    p = [float(r["probability"]) for r in rows]
    y = [bool(r["correct"]) for r in rows]
    groups = [objects[r["sample_id"]] for r in rows]
    if plot is not None:
        title = f"best grasp, {len(paths)} seeds' held-out predictions pooled"
        plot_reliability(reliability(p, y), str(plot), title)
    print(
        json.dumps(
            {
                "files": [str(path) for path in paths],
                "predictions": len(rows),
                "images": len({r["sample_id"] for r in rows}),
                "objects": len(set(groups)),
                "right": int(sum(y)),
                "mean_probability": round(float(np.mean(p)), 4),
                "ece": round(reliability(p, y)["ece"], 4),
                "ece_2.5_97.5_resampling_objects": list(ece_interval(p, y, groups)),
                "ece_if_calibrated_2.5_50_97.5": list(calibrated_ece(p)),
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    arguments = sys.argv[1:]
    target = None
    if arguments[:1] == ["--plot"]:
        target, arguments = Path(arguments[1]), arguments[2:]
    main([Path(p) for p in arguments], target)
