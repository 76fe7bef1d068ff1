"""The grasp-geometry probe's attempts, by object kind and outcome::

    python studies/grasp_geometry_summary.py reports/studies/grasp_geometry_probe/geometry_1000-1029.txt

Reads the ``attempt …`` lines of ``studies/grasp_geometry_probe.py``'s output and prints, per kind and outcome
(lifted, slipped), the attempts and each one's offset across the closing axis from the object's vertical axis
(millimetres) and the closing axis's angle to the object's body axes (degrees), in order; and, for the attempts
the service measured, how its ``centre_offset_m`` compares with the simulator's offset across.
"""

from __future__ import annotations

import re
import sys
from collections import defaultdict
from pathlib import Path

LINE = re.compile(
    r"attempt (?P<cause>\w+): (?P<kind>\w+).* angle to body axes (?P<angle>[\d.]+) deg; "
    r"offset across (?P<across>[\d.]+) mm"
)
CENTRE = re.compile(r"centre_offset_m (?P<centre>[\d.e-]+)")


def main(path: str) -> None:
    groups: dict[tuple[str, str], list[tuple[float, float]]] = defaultdict(list)
    measured: list[tuple[str, float, float]] = []
    for line in Path(path).read_text().splitlines():
        found = LINE.match(line)
        if found is None or found["cause"] not in ("success", "slip"):
            continue
        across, angle = float(found["across"]), float(found["angle"])
        groups[found["kind"], found["cause"]].append((across, angle))
        centre = CENTRE.search(line)
        if centre is not None:
            measured.append((found["cause"], across, float(centre["centre"]) * 1000))
    for (kind, cause), rows in sorted(groups.items()):
        offsets = " ".join(f"{a:.0f}" for a, _ in sorted(rows))
        angles = " ".join(f"{g:.0f}" for _, g in sorted(rows, key=lambda r: r[1]))
        print(f"{kind:8s} {cause:7s} {len(rows):3d}  across (mm): {offsets}")
        print(f"{'':20s} angle (deg): {angles}")
    for cause in ("slip", "success"):
        rows = [(a, c) for k, a, c in measured if k == cause]
        near = sum(abs(a - c) <= 5 for a, c in rows)
        print(f"{cause}: the service's centre offset within 5 mm of the offset across: {near}/{len(rows)}")


if __name__ == "__main__":
    main(sys.argv[1])
