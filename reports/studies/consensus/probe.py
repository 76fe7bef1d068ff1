"""Exploration (not a CV run): re-rank each cached test image's candidates by a neighbourhood consensus.

    .venv/bin/python reports/studies/consensus/probe.py > reports/studies/consensus/output.txt

Reads the caches of ``../forest_variants/cache_folds.py`` (Cornell + Jacquard, no trials, pipeline seeds 0 / 1 / 2
in /tmp/probe/c{0,1,2}): each image's candidates, their forest probabilities, first-step log-odds and correctness.
``base`` ranks by the fold model's own blend; the others by a Gaussian-kernel mean of the blended score over
nearby candidates (centre distance in units of the candidate's opening, angle, log opening): ``mean`` alone, ``mix``
half the candidate's own score and half the mean. Prints top-1 counts per pipeline seed, of 231, and Cornell's of 171.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

CACHE = Path("/tmp/probe")


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 1 / (1 + np.exp(-x))


def blended(test: dict, weight: float) -> np.ndarray:
    forest = test["forest"]
    return forest if weight == 0 else (1 - weight) * forest + weight * sigmoid(test["first"])


def consensus(test: dict, weight: float, sigma_xy: float, sigma_angle_deg: float, mode: str) -> np.ndarray:
    """Each candidate's score as a kernel mean over its neighbours' (``mean``), or half its own (``mix``)."""
    score = blended(test, weight)
    params = test["params"]
    centre = np.hypot(params[:, None, 0] - params[None, :, 0], params[:, None, 1] - params[None, :, 1])
    angle = np.abs(params[:, None, 2] - params[None, :, 2]) % np.pi
    angle = np.minimum(angle, np.pi - angle)
    opening = np.abs(np.log(params[:, None, 3] / params[None, :, 3]))
    kernel = np.exp(
        -0.5
        * (
            (centre / (sigma_xy * params[:, 3:4])) ** 2
            + (angle / np.radians(sigma_angle_deg)) ** 2
            + (opening / 0.3) ** 2
        )
    )
    mean = (kernel * score[None, :]).sum(1) / kernel.sum(1)
    return mean if mode == "mean" else 0.5 * score + 0.5 * mean


def main() -> None:
    results: dict[tuple[int, str], dict] = {}
    for seed in (0, 1, 2):
        for fold in range(5):
            with open(CACHE / f"c{seed}" / f"fold{fold}.pkl", "rb") as handle:
                cached = pickle.load(handle)
            weight = cached["weight"]
            for test in cached["tests"]:
                outcome = {"base": test["correct"][np.argmax(blended(test, weight))], "ds": test["dataset"]}
                for sigma_xy in (0.15, 0.3, 0.6):
                    for sigma_angle in (10, 20):
                        for mode in ("mean", "mix"):
                            ranked = consensus(test, weight, sigma_xy, sigma_angle, mode)
                            outcome[(sigma_xy, sigma_angle, mode)] = test["correct"][np.argmax(ranked)]
                results[(seed, test["sample_id"])] = outcome
    keys = [k for k in next(iter(results.values())) if k != "ds"]
    for key in keys:
        per_seed = [sum(bool(r[key]) for (s, _), r in results.items() if s == seed) for seed in (0, 1, 2)]
        cornell = sum(bool(r[key]) for r in results.values() if r["ds"] == "cornell")
        print(key, per_seed, sum(per_seed), "cornell", cornell)


if __name__ == "__main__":
    main()
