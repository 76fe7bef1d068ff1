"""How far the grip site ended from its grasp position, by the attempt's outcome, from cluttered tables' records::

    python studies/clutter_reach_error.py SUMMARY_CLUTTER_JSON [...]

The simulated robot's arm tracks its target to within a tolerance (``clients.baxter_sim.grasping``'s
``REACH_TOLERANCE_M``, past which the attempt is ``unreachable``); each clutter attempt records the error left
after the descent (``reach_error_m``, from the stop that added it on). Prints, per outcome over all the summaries,
the attempts with a recorded error, its median and largest, and how many were over 5 mm and over 10 mm
(millimetres).
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path


def main(paths: list[str]) -> None:
    by_cause: dict[str, list[float]] = {}
    for path in paths:
        for table in json.loads(Path(path).read_text())["per_table"]:
            for attempt in table["attempts"]:
                error = attempt["outcome"].get("reach_error_m")
                if error is not None:
                    by_cause.setdefault(attempt["cause"], []).append(float(error))
    print("| outcome | attempts | median mm | largest mm | over 5 mm | over 10 mm |")
    print("|---|---:|---:|---:|---:|---:|")
    for cause, errors in sorted(by_cause.items()):
        print(
            f"| {cause} | {len(errors)} | {statistics.median(errors) * 1000:.1f} | {max(errors) * 1000:.1f} | "
            f"{sum(e > 0.005 for e in errors)} | {sum(e > 0.01 for e in errors)} |"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
