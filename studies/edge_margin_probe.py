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
from app.training.execution_trials import ExecutionTrials, _grouped_auc, measured_features, read_all_trials

BANDS_M = ((-1.0, 0.0), (0.0, 0.005), (0.005, 0.01), (0.01, 0.02), (0.02, 1.0))


def _auc_with(trials: ExecutionTrials, names: tuple[str, ...]) -> float | None:
    """The stage's grouped CV AUC fitted on ``names`` alone (the others' columns read as never measured)."""
    features = trials.features.copy()
    features[:, [i for i, name in enumerate(FEATURE_NAMES) if name not in names]] = np.nan
    masked = ExecutionTrials(features, trials.lifted, trials.seeds, trials.model_fingerprint, trials.skipped)
    assert measured_features(masked) == names
    return _grouped_auc(masked)["stage"]


def main(folders: list[str]) -> None:
    trials = read_all_trials([Path(f) for f in folders])
    margin = trials.features[:, FEATURE_NAMES.index("edge_margin_m")]
    unmeasured = int(np.isnan(margin).sum())
    print(f"{trials.lifted.size} tries of {np.unique(trials.seeds).size} seeds, {int(trials.lifted.sum())} lifted; "
          f"{trials.rechecked} rechecked from their frames; margin not measured on {unmeasured}")  # fmt: skip
    for low, high in BANDS_M:
        band = (margin >= low) & (margin < high)
        rate = trials.lifted[band].mean() if band.any() else float("nan")
        print(f"  edge margin {low * 100:5.1f} .. {high * 100:5.1f} cm: {int(band.sum()):3d} tries, lifted {rate:.2f}")
    print(f"stage AUC (grouped by seed): the five earlier features {_auc_with(trials, FEATURES_BEFORE_EDGE_MARGIN)}, "
          f"with edge_margin_m {_auc_with(trials, FEATURE_NAMES)}")  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:])
