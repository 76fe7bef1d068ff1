"""Two runs of the same seeds compared seed by seed, for a change that acts only on some answers::

    PYTHONPATH=. .venv/bin/python studies/paired_tables.py BEFORE.json AFTER.json [MARK]

The last line is the per-attempt difference (after minus before, in points) over the seeds both runs hold, with
its 95 % bootstrap interval: the seeds resampled with replacement 10,000 times (numpy's generator, seed 0), each
resample's per-attempt success recomputed from its seeds' attempts both ways. The seed is the unit a table's
attempts depend on, so it is what is resampled.

``BEFORE`` and ``AFTER`` are summaries of the robot client (cluttered tables' ``per_table`` or one-object runs'
``per_episode``; :mod:`studies.merge_runs` joins runs made in parts). A seed's record in ``AFTER`` is **marked**
when one of its answers has ``touching_split`` equal to ``MARK`` (default ``fallback``: the service split touching
objects because every candidate was vetoed, ``reports/studies/split_fallback/``), or, with ``MARK`` ``excluded``,
when one of its requests sent rectangles as ``exclude`` (``reports/studies/exclude_failed_v0009/``), or, with
``MARK`` ``squared``, when a grasp it executed was squared to the object's outline (``checks.squared_turn_deg``,
``reports/studies/square_to_outline/``: the squaring acts on the whole pool the execution stage orders, so a seed
may differ without a squared top-1, and the agreement check then only counts them). For the seeds
both runs hold, it
prints each marked seed's attempts both ways, and checks that every unmarked seed is the same in both: the same
attempts, each with the same cause, object and probability. A seed present in only one run is listed and left out.
Exits 1 when an unmarked seed differs, since then the change acted where it should not have.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np


def records(summary: dict[str, Any]) -> dict[int, list[dict[str, Any]]]:
    """Each seed's attempts (a one-object episode is one attempt)."""
    if "per_table" in summary:
        return {int(t["seed"]): list(t["attempts"]) for t in summary["per_table"]}
    return {int(e["seed"]): [e] for e in summary["per_episode"]}


def signature(attempt: dict[str, Any]) -> tuple[Any, ...]:
    """What must agree between two runs of an attempt the change did not touch."""
    probability = attempt.get("probability")
    return (attempt["cause"], attempt.get("object"), None if probability is None else round(float(probability), 9))


def acted(attempt: dict[str, Any], mark: str) -> bool:
    """Whether the change marked ``mark`` acted on ``attempt`` (see the module docstring)."""
    if mark == "excluded":
        return int(attempt.get("excluded") or 0) > 0
    if mark == "squared":
        return (attempt.get("checks") or {}).get("squared_turn_deg") is not None
    return attempt.get("touching_split") == mark


def compare(before: dict[str, Any], after: dict[str, Any], mark: str = "fallback") -> tuple[list[str], bool]:
    """The report's lines, and whether every unmarked seed agrees."""
    first, second = records(before), records(after)
    common = sorted(set(first) & set(second))
    lines: list[str] = []
    only = sorted(set(first) ^ set(second))
    if only:
        lines.append(f"in one run only, left out: {only}")
    marked = [s for s in common if any(acted(a, mark) for a in second[s])]
    differing = [
        s for s in common if s not in marked and [signature(a) for a in first[s]] != [signature(a) for a in second[s]]
    ]

    def lifted(attempts: list[dict[str, Any]]) -> int:
        return sum(a["cause"] == "success" for a in attempts)

    lines.append(f"{len(common)} seeds in both; marked ({mark!r} in the second run): {len(marked)}")
    for seed in marked:
        for name, attempts in (("before", first[seed]), ("after", second[seed])):
            causes = ", ".join(f"{a['cause']}{'*' if acted(a, mark) else ''}" for a in attempts)
            lines.append(f"  {seed} {name:6s} {lifted(attempts)}/{len(attempts)} lifted: {causes}")
    lines.append(f"  (* an attempt the change acted on: {mark})")
    b_lift = sum(lifted(first[s]) for s in marked)
    a_lift = sum(lifted(second[s]) for s in marked)
    b_n = sum(len(first[s]) for s in marked)
    a_n = sum(len(second[s]) for s in marked)
    lines.append(f"marked seeds: before {b_lift}/{b_n} attempts lifted, after {a_lift}/{a_n}")
    total_b = sum(lifted(first[s]) for s in common), sum(len(first[s]) for s in common)
    total_a = sum(lifted(second[s]) for s in common), sum(len(second[s]) for s in common)
    lines.append(f"all seeds in both: before {total_b[0]}/{total_b[1]}, after {total_a[0]}/{total_a[1]}")
    lines.append(f"unmarked seeds that differ: {len(differing)} {differing if differing else ''}".rstrip())
    difference, low, high = bootstrap_difference(
        [(lifted(first[s]), len(first[s])) for s in common], [(lifted(second[s]), len(second[s])) for s in common]
    )
    lines.append(
        f"per attempt, after minus before: {difference:+.1f} points, 95 % bootstrap interval [{low:+.1f}, {high:+.1f}]"
    )
    return lines, not differing


def bootstrap_difference(
    before: list[tuple[int, int]], after: list[tuple[int, int]], resamples: int = 10_000
) -> tuple[float, float, float]:
    """The per-attempt success of ``after`` minus ``before`` (points; each a list of (lifted, attempts) per seed, in
    the same order), and its 95 % bootstrap interval over the seeds (see the module docstring)."""
    b, a = np.asarray(before, dtype=np.float64), np.asarray(after, dtype=np.float64)
    if len(b) == 0 or b[:, 1].sum() == 0 or a[:, 1].sum() == 0:
        return float("nan"), float("nan"), float("nan")

    def rate(rows: np.ndarray) -> np.ndarray:
        return rows[..., 0].sum(axis=-1) / np.maximum(rows[..., 1].sum(axis=-1), 1.0)

    picks = np.random.default_rng(0).integers(0, len(b), size=(resamples, len(b)))
    spread = 100.0 * (rate(a[picks]) - rate(b[picks]))
    low, high = np.percentile(spread, [2.5, 97.5])
    return float(100.0 * (rate(a) - rate(b))), float(low), float(high)


def main(argv: list[str]) -> int:
    if len(argv) not in (2, 3):
        print(__doc__, file=sys.stderr)
        return 2
    before, after = (json.loads(Path(p).read_text()) for p in argv[:2])
    lines, agree = compare(before, after, *argv[2:])
    print("\n".join(lines))
    return 0 if agree else 1


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
