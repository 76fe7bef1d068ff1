"""How a check the execution stage may read beside v0009's five features relates to the simulated Baxter's lifts,
on a robot's spread tries (execution-trials folders; collection seeds, never reported)::

    PYTHONPATH=. .venv/bin/python studies/edge_margin_probe.py [--feature NAME] TRIALS_DIR [TRIALS_DIR …]

``NAME`` is ``edge_margin_m`` (the plates' margin inside the object's edge, :mod:`app.core.plate_edge`; the
default) or ``across_offset_fraction`` (how far off the object's middle across the closing axis). The folders'
records hold the service's checks as it answered them; a check added later is computed from each record's frame
as the training job does (:func:`app.training.execution_trials.read_all_trials`). Prints the lift rate by band of
the check, and the execution stage's grouped (by seed) cross-validated AUC with the five earlier features and with
the check beside them.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from app.core.execution_ranking import FEATURE_NAMES, FEATURES_BEFORE_EDGE_MARGIN
from app.training.execution_trials import grouped_auc, read_all_trials

#: Each check's bands (the fraction's last open above: it exceeds 1 when the object's extent lies to one side of
#: the grasp's line), and how a band is printed.
BANDS = {
    "edge_margin_m": (
        ((-1.0, 0.0), (0.0, 0.005), (0.005, 0.01), (0.01, 0.02), (0.02, 1.0)),
        "  edge margin {low:5.1f} .. {high:5.1f} cm",
        100.0,
    ),
    "across_offset_fraction": (
        ((0.0, 0.05), (0.05, 0.2), (0.2, 0.4), (0.4, 0.5), (0.5, 0.6), (0.6, 0.69), (0.69, np.inf)),
        "  across-offset fraction {low:4.2f} .. {high:4.2f}",
        1.0,
    ),
}
USAGE = "usage: studies/edge_margin_probe.py [--feature edge_margin_m|across_offset_fraction] TRIALS_DIR [TRIALS_DIR …]"


def main(argv: list[str]) -> None:
    feature = "edge_margin_m"
    if argv[:1] == ["--feature"]:
        feature, argv = (argv[1], argv[2:]) if len(argv) > 1 else ("", [])
    if feature not in BANDS or not argv:
        raise SystemExit(USAGE)
    bands, label, scale = BANDS[feature]
    trials = read_all_trials([Path(f) for f in argv], recheck=True)
    values = trials.features[:, FEATURE_NAMES.index(feature)]
    unmeasured = int(np.isnan(values).sum())
    what = "margin" if feature == "edge_margin_m" else feature
    print(f"{trials.lifted.size} tries of {np.unique(trials.seeds).size} seeds, {int(trials.lifted.sum())} lifted; "
          f"{trials.rechecked} rechecked from their frames; {what} not measured on {unmeasured}")  # fmt: skip
    for low, high in bands:
        band = (values >= low) & (values < high)
        rate = trials.lifted[band].mean() if band.any() else float("nan")
        print(f"{label.format(low=low * scale, high=high * scale)}: {int(band.sum()):3d} tries, lifted {rate:.2f}")
    with_it = (*FEATURES_BEFORE_EDGE_MARGIN, feature)
    before, after = (grouped_auc(trials, names)["stage"] for names in (FEATURES_BEFORE_EDGE_MARGIN, with_it))
    print(f"stage AUC (grouped by seed): the five earlier features {before}, with {feature} {after}")


if __name__ == "__main__":
    main(sys.argv[1:])
