"""Lift rate of physics-tried labels by their lever about the closing axis (``reports/synth/label_trials/``).

    python studies/label_lever.py DATASET TRIALS_JSONL > OUT.txt

DATASET is the synthetic folder the trials were drawn from (its ``scene.json`` files hold each label's world grasp
and the object's settled pose); TRIALS_JSONL is ``clients.baxter_sim.label_trials``' per-trial output. The lever is
the horizontal distance from the label's closing axis (through its contacts' midpoint) to the object's body
position, ``|a_x r_y − a_y r_x|``: the centre of mass for the single-piece shapes, their box's centre for L-shapes.
Unreachable tries are left out, as in the trials' own precision.
"""

from __future__ import annotations

import collections
import json
import sys
from pathlib import Path

BANDS_M = ((0.0, 0.01), (0.01, 0.02), (0.02, 0.03), (0.03, 0.04), (0.04, 1.0))


def levers(dataset: Path, trials: Path) -> list[tuple[str, str, float, str]]:
    """(label, shape, lever_m, cause) of every reached trial."""
    out = []
    for line in trials.read_text().splitlines():
        trial = json.loads(line)
        if trial["cause"] == "unreachable":
            continue
        scene = json.loads((dataset / f"{trial['sample']}scene.json").read_text())
        grasp = scene["labels_world"][f"{trial['label']}s"][trial["row"]]
        centre = scene["objects"][0]["position_m"]
        rx, ry = centre[0] - grasp[0], centre[1] - grasp[1]
        lever = abs(grasp[3] * ry - grasp[4] * rx)
        out.append((trial["label"], trial["object_id"].split("-")[1], lever, trial["cause"]))
    return out


def main(dataset: Path, trials: Path) -> None:
    rows = levers(dataset, trials)
    for label in ("positive", "negative"):
        print(f"{label}s: lifted / tried by lever (metres)")
        for kind in ("all", *sorted({r[1] for r in rows})):
            cells = []
            for low, high in BANDS_M:
                band = [r for r in rows if r[0] == label and kind in ("all", r[1]) and low <= r[2] < high]
                cells.append(f"[{low:.2f},{high:.2f}) {sum(r[3] == 'success' for r in band)}/{len(band)}")
            print(f"  {kind:9s} " + "  ".join(cells))
        failed = collections.Counter(r[3] for r in rows if r[0] == label and r[2] >= 0.04 and r[3] != "success")
        print(f"  failures at a lever of 4 cm or more: {dict(sorted(failed.items()))}")


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
