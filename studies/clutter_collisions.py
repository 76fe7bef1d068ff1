"""The collisions of cluttered-table runs, and how many were a lemon's tilt, from the tables' records::

    python studies/clutter_collisions.py SUMMARY_CLUTTER_JSON [...]

The simulator's judge (:func:`clients.baxter_sim.grasping._disturbed`) calls an attempt a collision when a
neighbour's up axis tilted more than ``KNOCKED_OVER_DEG`` on the way down. A lemon has no up to keep. Prints, per
summary, a Markdown row: the lifted attempts, the collisions, and those whose detail names a lemon knocked over.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

KNOCKED = re.compile(r"neighbour (\d+) over")


def main(paths: list[str]) -> None:
    print("| summary | lifted / attempts | collisions | a lemon tilted |")
    print("|---|---:|---:|---:|")
    for path in paths:
        summary = json.loads(Path(path).read_text())
        collisions = lemons = 0
        for table in summary["per_table"]:
            kinds = [spec["kind"] for spec in table["objects"]]
            for attempt in table["attempts"]:
                if attempt["cause"] != "collision":
                    continue
                collisions += 1
                knocked = KNOCKED.search(attempt["outcome"].get("detail", ""))
                lemons += bool(knocked) and kinds[int(knocked.group(1))] == "lemon"
        print(f"| `{path}` | {summary['successes']}/{summary['attempts']} | {collisions} | {lemons} |")


if __name__ == "__main__":
    main(sys.argv[1:])
