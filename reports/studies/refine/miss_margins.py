"""Exploration: in each miss, how the wrong best grasp differs from the best-ranked right candidate.

    .venv/bin/python reports/studies/refine/miss_margins.py CACHE_DIR [CACHE_DIR ...]

Reads ``outer_candidates.pkl`` (``consensus_capture.py``: the candidates as served, with the quota). For every
held-out Cornell or Jacquard image whose served best grasp is wrong, the chosen object's first right candidate in
the ranking (if any) is compared with the best: its rank (0 = best), the gap in ranking score, and both rectangles'
openings and jaws (px), centre off the object's middle (u² + v², ``centre_prior.py``) and angle to the object's
major axis (degrees). Prints one line per miss, then the medians and shares over the misses.
"""

from __future__ import annotations

import pickle
import statistics
import sys
from pathlib import Path

import numpy as np
from centre_prior import off_centre  # this folder's, on sys.path as the script's own
from consensus import _order

from app.core.detection import ranking_probability
from app.core.rectangles import angle_difference


def chosen_object(image: dict) -> tuple[dict, np.ndarray]:
    """The object the served detection answered with and its candidates' order, as the detector chooses."""
    bests = []
    for found in image["objects"]:
        score = ranking_probability(found["forest"], found["first_step"], image["first_step_weight"])
        order = _order(score, found["first_step"])
        bests.append((float(score[order[0]]), found, score, order))
    k = max(range(len(bests)), key=lambda i: (bests[i][0], -i))
    return bests[k][1], (bests[k][2], bests[k][3])


def main(caches: list[Path]) -> None:
    misses, margins = 0, []
    for cache in caches:
        with open(cache / "outer_candidates.pkl", "rb") as handle:
            images = pickle.load(handle)
        for image in images:
            if image["trial_labels"]:
                continue
            found, (score, order) = chosen_object(image)
            if found["correct"][order[0]]:
                continue
            misses += 1
            right = order[found["correct"][order]]
            if right.size == 0:
                print(cache.name, image["sample_id"], "no right candidate")
                continue
            top, first = int(order[0]), int(right[0])
            params = found["params"]
            major = np.arctan2(found["axes"][1][0][1], found["axes"][1][0][0])
            pair = params[[top, first]]
            margin = {
                "rank": int(np.flatnonzero(order == first)[0]),
                "gap": float(score[top] - score[first]),
                "opening": pair[:, 3].round().tolist(),
                "jaw": pair[:, 4].round().tolist(),
                "off_centre": off_centre(pair, found["axes"]).round(2).tolist(),
                "to_major_deg": np.degrees(angle_difference(pair[:, 2], major)).round().tolist(),
            }
            margins.append(margin)
            print(cache.name, image["sample_id"], margin)
    print(f"{misses} misses, {misses - len(margins)} without a right candidate")
    print("first right candidate's rank, median:", statistics.median(m["rank"] for m in margins))
    print("score gap to it, median:", round(statistics.median(m["gap"] for m in margins), 4))
    for key in ("opening", "jaw", "off_centre", "to_major_deg"):
        larger = np.mean([m[key][0] > m[key][1] for m in margins])
        equal = np.mean([m[key][0] == m[key][1] for m in margins])
        print(f"{key}: best larger than the right one in {larger:.2f} of the misses, equal in {equal:.2f}")


if __name__ == "__main__":
    main([Path(p) for p in sys.argv[1:]])
