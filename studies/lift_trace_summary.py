"""The lift-trace probe's outputs summarised: how the answered grasps that slipped differ from those that lifted.

Run with any Python (numpy only) on the files ``studies/lift_trace_probe.py`` printed::

    python studies/lift_trace_summary.py reports/studies/lift_trace_probe/lift_trace_*.txt

Per attempt that reached the lift, it pairs the answered grasp's checks and execution probability with the grip at
the lift's start: the fingers' mean travel from open and the weaker finger's normal force. The **excess closure**
is how much farther the fingers had closed than the lifted attempts' straight-line fit of travel on the service's
``width_m`` predicts: a grip whose object was already giving way as the fingers closed. Prints the tables of
``reports/studies/lift_trace_probe/README.md``.
"""

from __future__ import annotations

import re
import sys
from collections import Counter
from pathlib import Path

import numpy as np

ANSWER = re.compile(r"  answered: probability ([\d.na]+), execution ([\d.na]+); (.*)")
GRIP = re.compile(r"  (\w+): travel l/r ([\d.-]+)/([\d.-]+) cm, force l/r ([\d.-]+)/([\d.-]+) N")
ATTEMPT = re.compile(r"\((?:'(\w+)'|None), '(\w+)'\)")
#: The causes of an attempt whose grasp reached the lift (the probe traces only those).
LIFTED_OR_NOT = ("success", "slip", "miss")
#: Thresholds the tables count against: a grip closed this much farther than predicted (cm); antipodal angles (°).
EXCESS_CM = 0.3
ANTIPODAL_DEG = (30.0, 43.5, 50.0)


def read(paths: list[Path]) -> tuple[list[dict], list[tuple[str | None, str]], int, int]:
    """(one record per traced attempt, every attempt's (kind, cause), tables, tables cleared)."""
    rows: list[dict] = []
    attempts: list[tuple[str | None, str]] = []
    tables = cleared = 0
    for path in paths:
        answer: dict | None = None
        pending: list[dict] = []
        seed = -1
        for line in path.read_text().splitlines():
            if line.startswith("table "):
                seed, pending = int(line.split()[1]), []
            elif match := ANSWER.match(line):
                answer = {"probability": float(match[1]), "execution": float(match[2])}
                for pair in match[3].split(", "):
                    name, value = pair.split(" ")
                    answer[name] = float(value)
            elif (match := GRIP.match(line)) and answer is not None:
                answer.update(
                    seed=seed,
                    cause=match[1],
                    travel_cm=(float(match[2]) + float(match[3])) / 2,
                    force_n=min(float(match[4]), float(match[5])),
                )
                pending.append(answer)
                answer = None
            elif line.startswith("  objects"):
                tables += 1
                listed, tried = line.split(";", 1)
                table = [(kind or None, cause) for kind, cause in ATTEMPT.findall(tried)]
                attempts += table
                cleared += sum(cause == "success" for _, cause in table) == len(re.findall(r"'\w+'", listed))
                traced = [entry for entry in table if entry[1] in LIFTED_OR_NOT]
                if len(traced) != len(pending):
                    raise SystemExit(f"table {seed}: {len(traced)} attempts reached the lift, {len(pending)} traced")
                for (kind, cause), row in zip(traced, pending, strict=True):
                    if cause != row["cause"]:
                        raise SystemExit(f"table {seed}: an attempt listed as {cause} was traced as {row['cause']}")
                    row["kind"] = kind
                    rows.append(row)
    return rows, attempts, tables, cleared


def main(paths: list[Path]) -> None:
    rows, attempts, tables, cleared = read(paths)
    causes = Counter(cause for _, cause in attempts)
    print(f"{tables} tables, {cleared} cleared; {len(attempts)} attempts: {dict(causes)}")
    lifted = [row for row in rows if row["cause"] == "success"]
    slope, intercept = np.polyfit([row["width_m"] * 100 for row in lifted], [row["travel_cm"] for row in lifted], 1)
    print(f"lifted attempts' fit: travel_cm = {slope:.3f} × width_cm + {intercept:.3f}")
    for row in rows:
        row["excess_cm"] = row["travel_cm"] - (slope * row["width_m"] * 100 + intercept)
    print("\nevery attempt that did not lift (seed, kind, cause, antipodal °, width cm, edge margin cm, travel cm,")
    print("excess cm, weaker finger N, execution probability):")
    for row in sorted((r for r in rows if r["cause"] != "success"), key=lambda r: (r["cause"], r["kind"], r["seed"])):
        print(
            f"  {row['seed']} {row['kind']:8s} {row['cause']:5s} {row['antipodal_deg']:5.1f}"
            f" {row['width_m'] * 100:4.1f} {row['edge_margin_m'] * 100:5.1f} {row['travel_cm']:4.2f}"
            f" {row['excess_cm']:5.2f} {row['force_n']:5.1f} {row['execution']:.3f}"
        )
    print("\nby cause: attempts, median antipodal °, width cm, edge margin cm, centre offset cm, travel cm, weaker N,")
    print(f"execution probability; how many closed > {EXCESS_CM} cm beyond the fit; how many over each antipodal:")
    for cause in LIFTED_OR_NOT:
        group = [row for row in rows if row["cause"] == cause]
        if not group:
            continue

        def median(name: str, scale: float = 1.0, rows: list[dict] = group) -> float:
            return float(np.median([row[name] for row in rows])) * scale

        over = ", ".join(f"> {t:g}°: {sum(row['antipodal_deg'] > t for row in group)}" for t in ANTIPODAL_DEG)
        print(
            f"  {cause:7s} {len(group):3d}  {median('antipodal_deg'):5.1f} {median('width_m', 100):4.2f}"
            f" {median('edge_margin_m', 100):4.2f} {median('centre_offset_m', 100):4.2f} {median('travel_cm'):4.2f}"
            f" {median('force_n'):5.1f} {median('execution'):.3f};"
            f" excess: {sum(row['excess_cm'] > EXCESS_CM for row in group)}; {over}"
        )
    print("\nby kind, lifted / slipped / missed:")
    kinds = Counter((row["kind"], row["cause"]) for row in rows)
    for kind in sorted({row["kind"] for row in rows}):
        print(f"  {kind:8s} " + " / ".join(str(kinds[(kind, cause)]) for cause in LIFTED_OR_NOT))


if __name__ == "__main__":
    main([Path(arg) for arg in sys.argv[1:]])
