"""Does a collection remake this folder's trials? Compares a collected folder's per-frame JSONs with ``trials.csv``.

    python reports/sim/collect/compare_trials.py /path/to/baxter-sim

Per tried rectangle (seed, rank in the service's top 20): whether the same rectangle was tried (centre and opening
within 0.06 px, the CSV's rounding) and whether it was lifted as before (the label training reads: lifted → cpos).
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
FIELDS = (("x_px", "x"), ("y_px", "y"), ("opening_px", "opening_px"))


def main(folder: Path) -> None:
    with open(HERE / "trials.csv", newline="") as handle:
        before = {(int(r["seed"]), int(r["rank"])): r for r in csv.DictReader(handle)}
    compared = same_rectangle = same_label = lifted_now = 0
    unmatched, flipped = [], []
    for path in sorted(folder.glob("pcd*.json")):
        frame = json.loads(path.read_text())
        for trial in frame["trials"]:
            key = (frame["seed"], trial["rank"])
            old = before.get(key)
            if old is None:
                unmatched.append(key)
                continue
            compared += 1
            same_rectangle += all(abs(float(old[column]) - trial[field]) < 0.06 for column, field in FIELDS)
            was, now = old["cause"] == "success", trial["cause"] == "success"
            same_label += was == now
            lifted_now += now
            if was != now:
                flipped.append((*key, old["cause"], trial["cause"]))
    lifted_before = sum(r["cause"] == "success" for r in before.values())
    print(f"trials in trials.csv: {len(before)}; compared by (seed, rank): {compared}")
    print(f"tried at a rank not tried before: {len(unmatched)}; same rectangle: {same_rectangle}")
    print(f"same label (lifted or not): {same_label}; lifted among those compared: {lifted_now}")
    print(f"lifted in trials.csv: {lifted_before}")
    print("first label flips (seed, rank, before, now):", flipped[:10])


if __name__ == "__main__":
    main(Path(sys.argv[1]))
