"""How the plates' margin inside the object's edge (``edge_margin_m``, :mod:`app.core.plate_edge`) relates to the
simulated Baxter's lifts, on a robot's spread tries (execution-trials folders; collection seeds, never reported)::

    PYTHONPATH=. .venv/bin/python studies/edge_margin_probe.py TRIALS_DIR [TRIALS_DIR …]

The folders' records hold the service's checks as it answered them; ``edge_margin_m``, added later, is computed
from each record's frame as the training job does (:func:`app.training.execution_trials.read_all_trials`). Prints
the lift rate by margin band, and the execution stage's grouped (by seed) cross-validated AUC with the five
earlier features and with the margin beside them.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from app.core.execution_ranking import FEATURE_NAMES, FEATURES_BEFORE_EDGE_MARGIN
from app.training.execution_trials import grouped_auc, read_all_trials

BANDS_M = ((-1.0, 0.0), (0.0, 0.005), (0.005, 0.01), (0.01, 0.02), (0.02, 1.0))


def main(folders: list[str]) -> None:
    trials = read_all_trials([Path(f) for f in folders], recheck=True)
    margin = trials.features[:, FEATURE_NAMES.index("edge_margin_m")]
    unmeasured = int(np.isnan(margin).sum())
    print(f"{trials.lifted.size} tries of {np.unique(trials.seeds).size} seeds, {int(trials.lifted.sum())} lifted; "
          f"{trials.rechecked} rechecked from their frames; margin not measured on {unmeasured}")  # fmt: skip
    for low, high in BANDS_M:
        band = (margin >= low) & (margin < high)
        rate = trials.lifted[band].mean() if band.any() else float("nan")
        print(f"  edge margin {low * 100:5.1f} .. {high * 100:5.1f} cm: {int(band.sum()):3d} tries, lifted {rate:.2f}")
    before, after = (grouped_auc(trials, names)["stage"] for names in (FEATURES_BEFORE_EDGE_MARGIN, FEATURE_NAMES))
    print(f"stage AUC (grouped by seed): the five earlier features {before}, with edge_margin_m {after}")


if __name__ == "__main__":
    main(sys.argv[1:])
