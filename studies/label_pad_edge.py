"""Lift rate of physics-tried labels by how far above the top-down executor's fingertips they lie
(``reports/synth/label_trials/``; run in ``.venv-synth``).

    MUJOCO_GL=egl PYTHONPATH=. .venv-synth/bin/python studies/label_pad_edge.py DATASET TRIALS_JSONL -- SYNTH_ARGS…

SYNTH_ARGS are the ``python -m synth`` arguments the dataset was made with: each tried label's scene is settled
again from them (deterministic by seed), and its object's surface points drawn as the labeller drew them, so the
fingertips' height is the labeller's own (:func:`synth.labels.executor_band`: ``close_below_top_m`` under the highest
point within ``top_radius_m``, never under ``tip_above_table_m``). "Low" objects are those whose fingertips stop at
that floor. Unreachable tries are left out, as in the trials' own precision.
"""

from __future__ import annotations

import collections
import json
import sys
from pathlib import Path

import numpy as np

from synth.cli import parser, settings_from
from synth.frame import FrameEngine

THRESHOLDS_M = (0.002, 0.003, 0.004, 0.005, 0.006)


def margins(dataset: Path, trials: Path, synth_args: list[str]) -> list[tuple[str, bool, float, str]]:
    """(label, low, metres above the fingertips, cause) of every reached trial."""
    settings = settings_from(parser().parse_args(synth_args))
    engine, labels = FrameEngine(settings), settings.labels
    out = []
    for line in trials.read_text().splitlines():
        trial = json.loads(line)
        if trial["cause"] == "unreachable":
            continue
        scene_json = json.loads((dataset / f"{trial['sample']}scene.json").read_text())
        grasp = np.array(scene_json["labels_world"][f"{trial['label']}s"][trial["row"]])
        scene = engine.scene(scene_json["index"], scene_json["attempt"])
        points = scene.surfaces[0].sample_surface(scene.rng_labels, labels.collision_points)[0]
        near = np.linalg.norm(points[:, :2] - grasp[None, :2], axis=1) <= labels.top_radius_m
        top = float(points[near, 2].max()) if near.any() else float(grasp[2])
        low = top - labels.close_below_top_m < labels.tip_above_table_m
        tip = max(top - labels.close_below_top_m, labels.tip_above_table_m)
        out.append((trial["label"], low, float(grasp[2]) - tip, trial["cause"]))
    return out


def main(dataset: Path, trials: Path, synth_args: list[str]) -> None:
    rows = margins(dataset, trials, synth_args)
    for label in ("positive", "negative"):
        print(f"{label}s: lifted / tried by height above the fingertips (2 mm bands)")
        for low in (True, False):
            bands: dict[int, list[int]] = collections.defaultdict(lambda: [0, 0])
            for lab, is_low, margin, cause in rows:
                if lab == label and is_low == low:
                    band = bands[min(int(margin / 0.002), 9)]
                    band[0] += cause == "success"
                    band[1] += 1
            cells = "  ".join(f"{2 * k}-{2 * k + 2} mm {v[0]}/{v[1]}" for k, v in sorted(bands.items()))
            print(f"  {'low ' if low else 'tall'}  {cells}")
    positives = [r for r in rows if r[0] == "positive"]
    for threshold in THRESHOLDS_M:
        kept = [r for r in positives if r[2] >= threshold]
        lifted = sum(r[3] == "success" for r in kept)
        print(f"positives at least {threshold * 1000:.0f} mm above the fingertips: {lifted}/{len(kept)} lifted")


if __name__ == "__main__":
    split = sys.argv.index("--")
    main(Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[split + 1 :])
