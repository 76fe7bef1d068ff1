"""The learning curve's table and fit (plan: ``reports/studies/refine/learning_curve_plan.md``), from the outcomes
``studies/learning_curve.py`` wrote under ``reports/studies/refine/``.

    .venv/bin/python studies/learning_curve_fit.py [--plot PNG]

k = 12 is the caches c0–c2 (``outcomes/c{0,1,2}_per_opening.json``, their Cornell images); a ``subsample_k12``
run, when present, is printed as a check of the script against them and not fitted. Prints held-out Cornell top-1
per k and seed, the pooled error e(k), the fit e = a·k^(−b) (least squares on log e against log k, every measured
k) with the k it gives for e = 0.05, and the same fit with each seed left out in turn. ``--plot`` draws the
curve and the fit there (log-log).
"""

from __future__ import annotations

import json
import math
import re
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[1] / "reports" / "studies" / "refine"
TARGET_ERROR = 0.05
CORNELL_IMAGES = 57  # the development images of the 15 Cornell objects not locked away


Runs = dict[int, dict[int, list[tuple[str, bool]]]]


def measured() -> Runs:
    """Outcomes by k and seed: (object, right) per held-out Cornell image."""
    runs: Runs = defaultdict(dict)
    objects: dict[str, str] = {}
    for path in sorted((HERE / "learning_curve").glob("*.json")):
        k, seed = (int(x) for x in re.fullmatch(r".*_k(\d+)_s(\d+)", path.stem).groups())  # type: ignore[union-attr]
        if path.stem.startswith("subsample_k12"):
            continue
        rows = [o for fold in json.loads(path.read_text()).values() for o in fold]
        objects.update((o["sample_id"], o["object_id"]) for o in rows)
        outcomes = [(o["object_id"], o["correct"]) for o in rows]
        if len(outcomes) < CORNELL_IMAGES:
            print(f"{path.name}: {len(outcomes)} of {CORNELL_IMAGES} images so far, left out until it is complete")
            continue
        runs[k][seed] = outcomes
    for seed in range(3):
        outcomes = json.loads((HERE / "outcomes" / f"c{seed}_per_opening.json").read_text())
        runs[12][seed] = [(objects[o["sample_id"]], o["correct"]) for o in outcomes if o["sample_id"] in objects]
    return runs


def fit(points: dict[int, float]) -> tuple[float, float]:
    """(a, b) of e = a·k^(−b), least squares on log e against log k."""
    ks = np.array(sorted(points), dtype=float)
    errors = np.array([points[int(k)] for k in ks])
    slope, intercept = np.polyfit(np.log(ks), np.log(errors), 1)
    return math.exp(intercept), -slope


def pooled_errors(runs: Runs, seeds: set[int] | None = None) -> dict[int, float]:
    errors = {}
    for k, by_seed in runs.items():
        outcomes = [right for seed, values in by_seed.items() if seeds is None or seed in seeds for _, right in values]
        if outcomes:
            errors[k] = 1.0 - sum(outcomes) / len(outcomes)
    return errors


def report_fit(label: str, errors: dict[int, float]) -> None:
    a, b = fit(errors)
    needed = (a / TARGET_ERROR) ** (1.0 / b) if b > 0 else math.inf
    print(f"{label}: e = {a:.3f} k^-{b:.3f}; e = {TARGET_ERROR} at k = {needed:.0f} Cornell training objects")


def plot(runs: Runs, path: str) -> None:
    """Held-out error per seed (dots) and pooled (line) against k, with the fit extended to e = 0.05 (log-log)."""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    errors = pooled_errors(runs)
    a, b = fit(errors)
    figure, axes = plt.subplots(figsize=(6, 4))
    for k, by_seed in sorted(runs.items()):
        seed_errors = [1 - sum(right for _, right in v) / len(v) for v in by_seed.values()]
        axes.scatter([k] * len(by_seed), seed_errors, color="grey", s=12)
    ks = sorted(errors)
    axes.plot(ks, [errors[k] for k in ks], "o-", label="pooled over seeds")
    reach = np.geomspace(min(ks), (a / TARGET_ERROR) ** (1 / b), 50)
    axes.plot(reach, a * reach ** (-b), "--", label=f"fit e = {a:.2f} k^-{b:.2f}")
    axes.axhline(TARGET_ERROR, color="red", lw=0.8, label="the 95 % target")
    axes.set_xscale("log")
    axes.set_yscale("log")
    axes.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    axes.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    axes.set_xticks([3, 6, 9, 12, 14, 25, 50, 100], labels=["3", "6", "9", "12", "14", "25", "50", "100"])
    axes.set_yticks([0.05, 0.1, 0.2, 0.3, 0.5], labels=["0.05", "0.1", "0.2", "0.3", "0.5"])
    axes.set_xlabel("Cornell objects in the training set")
    axes.set_ylabel("held-out Cornell top-1 error")
    axes.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=120)


def main(plot_path: str | None = None) -> None:
    runs = measured()
    check = HERE / "learning_curve" / "subsample_k12_s0.json"
    if check.exists():
        rerun = {o["sample_id"]: o for fold in json.loads(check.read_text()).values() for o in fold}
        cached = json.loads((HERE / "outcomes" / "c0_per_opening.json").read_text())
        same = sum(
            o["correct"] == rerun[o["sample_id"]]["correct"]
            and abs(o["probability"] - rerun[o["sample_id"]]["probability"]) < 1e-9
            for o in cached
            if o["sample_id"] in rerun
        )
        right = sum(o["correct"] for o in rerun.values())
        print(f"check: this script's k = 12, seed 0: {right}/{len(rerun)}, the same outcome and probability as")
        print(f"  cache c0 on {same} of {len(rerun)} images (c0: {sum(r for _, r in runs[12][0])}/57)")
    print("k | seed: right/images | pooled top-1")
    for k in sorted(runs):
        cells = ", ".join(f"{seed}: {sum(r for _, r in v)}/{len(v)}" for seed, v in sorted(runs[k].items()))
        right = sum(r for v in runs[k].values() for _, r in v)
        total = sum(len(v) for v in runs[k].values())
        print(f"{k:2d} | {cells} | {right}/{total} = {right / total:.1%}")
    print("per object, right of its images over the seeds, by k:")
    tally: dict[str, dict[int, list[int]]] = defaultdict(lambda: defaultdict(lambda: [0, 0]))
    for k, by_seed in runs.items():
        for values in by_seed.values():
            for name, right in values:
                tally[name][k][0] += right
                tally[name][k][1] += 1
    for name, by_k in sorted(tally.items()):
        print(f"  {name:20s}", "  ".join(f"{k}: {by_k[k][0]}/{by_k[k][1]}" for k in sorted(by_k)))
    report_fit("pooled", pooled_errors(runs))
    seeds = {seed for by_seed in runs.values() for seed in by_seed}
    for left_out in sorted(seeds):
        report_fit(f"seed {left_out} left out", pooled_errors(runs, seeds - {left_out}))
    if plot_path:
        plot(runs, plot_path)


if __name__ == "__main__":
    main(sys.argv[2] if sys.argv[1:2] == ["--plot"] else None)
