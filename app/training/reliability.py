"""Does a probability mean what it says? Reliability bins and the expected calibration error (ECE).

Predictions are cut into ``bins`` equal-width probability bins; per bin the mean predicted probability (confidence)
and the observed rate of right grasps (accuracy). ECE = Σ_b (n_b / n) · |accuracy_b − confidence_b| (Guo et al.
2017): 0 for a perfectly calibrated predictor; a predictor that says 0.9 and is right half the time scores 0.4.
"""

from __future__ import annotations

import argparse
import csv
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

N_BINS = 10


def reliability(probabilities: Sequence[float], correct: Sequence[bool], bins: int = N_BINS) -> dict:
    """Per-bin counts, confidence and accuracy, and the ECE, of predictions in [0, 1] and their outcomes."""
    p = np.asarray(probabilities, dtype=np.float64)
    y = np.asarray(correct, dtype=np.float64)
    if p.shape != y.shape or p.ndim != 1 or p.size == 0:
        raise ValueError(f"need matching non-empty 1-D probabilities and outcomes, got {p.shape} and {y.shape}")
    if ((p < 0) | (p > 1) | ~np.isfinite(p)).any():
        raise ValueError("probabilities must lie in [0, 1]")
    index = np.minimum((p * bins).astype(int), bins - 1)
    table = []
    ece = 0.0
    for b in range(bins):
        chosen = index == b
        n = int(chosen.sum())
        if n == 0:
            table.append({"low": b / bins, "high": (b + 1) / bins, "count": 0, "confidence": None, "accuracy": None})
            continue
        confidence, accuracy = float(p[chosen].mean()), float(y[chosen].mean())
        ece += n / p.size * abs(accuracy - confidence)
        table.append(
            {
                "low": b / bins,
                "high": (b + 1) / bins,
                "count": n,
                "confidence": round(confidence, 4),
                "accuracy": round(accuracy, 4),
            }
        )
    return {
        "count": int(p.size),
        "ece": round(ece, 4),
        "mean_probability": round(float(p.mean()), 4),
        "accuracy": round(float(y.mean()), 4),
        "bins": table,
    }


def ece_interval(
    probabilities: Sequence[float],
    correct: Sequence[bool],
    groups: Sequence[str] | None = None,
    *,
    resamples: int = 2000,
    seed: int = 0,
    bins: int = N_BINS,
) -> tuple[float, float]:
    """The 2.5th and 97.5th percentiles of the ECE over bootstrap resamples: how far the figure of a few dozen
    images moves by chance alone. The binned ECE is biased upwards on few predictions, so the observed figure sits
    near the low end: this is a spread, not a confidence interval for the true ECE (:func:`calibrated_ece` gives
    the floor to compare with). With ``groups`` (an object id per prediction) whole groups are resampled, since
    the views of one object share their outcome more often than not, and an image bootstrap would be too narrow."""
    p = np.asarray(probabilities, dtype=np.float64)
    y = np.asarray(correct, dtype=bool)
    labels = np.asarray(groups if groups is not None else np.arange(p.size).astype(str))
    if labels.shape != p.shape:
        raise ValueError(f"need one group per prediction, got {labels.shape} for {p.shape}")
    names, group_of = np.unique(labels, return_inverse=True)
    members = [np.flatnonzero(group_of == g) for g in range(names.size)]
    rng = np.random.default_rng(seed)
    values = []
    for _ in range(resamples):
        rows = np.concatenate([members[g] for g in rng.integers(0, names.size, names.size)])
        values.append(reliability(p[rows], y[rows], bins)["ece"])
    low, high = np.percentile(values, [2.5, 97.5])
    return round(float(low), 4), round(float(high), 4)


def calibrated_ece(
    probabilities: Sequence[float], *, draws: int = 2000, seed: int = 0, bins: int = N_BINS
) -> tuple[float, float, float]:
    """The ECE a perfectly calibrated predictor would show on these predictions (each outcome drawn as a coin that
    lands right with the stated probability): the 2.5th, 50th and 97.5th percentiles over ``draws``. The binned
    ECE of a few dozen predictions is well above 0 by chance alone; this is that floor."""
    p = np.asarray(probabilities, dtype=np.float64)
    rng = np.random.default_rng(seed)
    values = [reliability(p, rng.random(p.size) < p, bins)["ece"] for _ in range(draws)]
    low, middle, high = np.percentile(values, [2.5, 50, 97.5])
    return round(float(low), 4), round(float(middle), 4), round(float(high), 4)


def plot_reliability(calibration: dict, path: str, title: str) -> None:
    """A reliability diagram (accuracy against confidence per bin, bar widths ∝ counts) as a PNG (matplotlib, from
    the dev/train extras)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(4.5, 4.5), dpi=120)
    filled = [b for b in calibration["bins"] if b["count"]]
    total = max(calibration["count"], 1)
    for b in filled:
        width = (b["high"] - b["low"]) * 0.9
        centre = (b["low"] + b["high"]) / 2
        axis.bar(centre, b["accuracy"], width=width, color="tab:blue", alpha=0.35 + 0.65 * b["count"] / total)
        axis.plot(b["confidence"], b["accuracy"], "o", color="tab:blue", markersize=3)
    axis.plot([0, 1], [0, 1], "--", color="grey", linewidth=1)
    axis.set_xlim(0, 1)
    axis.set_ylim(0, 1)
    axis.set_xlabel("predicted probability")
    axis.set_ylabel("observed rate of right grasps")
    axis.set_title(f"{title}\nECE {calibration['ece']:.3f} over {calibration['count']} grasps", fontsize=9)
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)


def interval_of_report(images_csv: Path, datasets: Sequence[str] = ()) -> dict:
    """The best-grasp ECE of an evaluation's ``images.csv`` (its images of ``datasets``, or all), with its
    bootstrap spread over objects and a calibrated predictor's ECE: for reports written before the summary held them."""
    with images_csv.open(newline="") as handle:
        rows = [r for r in csv.DictReader(handle) if r["found"] == "True"]
    rows = [r for r in rows if not datasets or r["dataset"] in datasets]
    if not rows:
        raise ValueError(f"{images_csv} has no found image of {', '.join(datasets) or 'any dataset'}")
    probabilities = [float(r["probability"]) for r in rows]
    correct = [r["correct"] == "True" for r in rows]
    groups = [r["object_id"] or r["sample_id"] for r in rows]
    return {
        "report": str(images_csv),
        "datasets": sorted({r["dataset"] for r in rows}),
        "images": len(rows),
        "objects": len(set(groups)),
        "ece": reliability(probabilities, correct)["ece"],
        "ece_95ci_objects": list(ece_interval(probabilities, correct, groups)),
        "ece_if_calibrated_2.5_50_97.5": list(calibrated_ece(probabilities)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m app.training.reliability",
        description="The best-grasp ECE of evaluation reports (images.csv), its spread, and a calibrated floor.",
    )
    parser.add_argument("images_csv", type=Path, nargs="+")
    parser.add_argument("--dataset", action="append", default=[], help="only this dataset's images (repeatable)")
    args = parser.parse_args(argv)
    print(json.dumps([interval_of_report(path, args.dataset) for path in args.images_csv], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
