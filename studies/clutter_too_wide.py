"""Which cluttered-table attempts were at objects the simulated gripper cannot span, from the tables' records::

    PYTHONPATH=. .venv/bin/python studies/clutter_too_wide.py SUMMARY_CLUTTER_JSON [...]

A random box or cylinder (the primitives, whose sizes each table's record holds) is **too wide** when along every
horizontal axis it is wider than the gripper the run sent opens, less the checks' margin on each side
(``CheckConfig.width_margin_m``): a box's shorter side, a cylinder's diameter. The mesh objects (can, bottle,
cereal, milk, lemon, bread) are counted as spannable. An attempt is at the object it was judged on; an attempt
without a usable grasp, at the objects left on the table (too wide when all of them are). Prints, per summary, the
too-wide objects and the attempts and failures at them and at the rest.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from app.core.grasp_checks import CheckConfig


def too_wide(spec: dict, limit_m: float) -> bool:
    """Whether the primitive ``spec`` (a table record's object) is wider than ``limit_m`` along every axis."""
    if spec["kind"] == "box":
        return 2 * min(spec["size"][0], spec["size"][1]) > limit_m
    if spec["kind"] == "cylinder":
        return 2 * spec["size"][0] > limit_m
    return False


def main(paths: list[str]) -> None:
    margin = CheckConfig().width_margin_m
    for path in paths:
        summary = json.loads(Path(path).read_text())
        limit = json.loads(summary["gripper"])["max_opening_m"] - 2 * margin
        objects = at_wide = failed_wide = at_rest = failed_rest = 0
        for table in summary["per_table"]:
            wide = [too_wide(spec, limit) for spec in table["objects"]]
            objects += sum(wide)
            for attempt in table["attempts"]:
                if attempt["cause"] == "no_detection":
                    left = table["left"]
                    on_wide = bool(left) and all(wide[k] for k in left)
                else:
                    on_wide = attempt.get("object") is not None and wide[attempt["object"]]
                failed = attempt["cause"] != "success"
                if on_wide:
                    at_wide, failed_wide = at_wide + 1, failed_wide + failed
                else:
                    at_rest, failed_rest = at_rest + 1, failed_rest + failed
        rest = (at_rest - failed_rest) / at_rest if at_rest else float("nan")
        total = sum(len(table["objects"]) for table in summary["per_table"])
        print(f"{path}: wider than {limit * 100:.2f} cm: {objects} of {total} "
              f"objects; attempts at them {at_wide} ({failed_wide} failed); at the rest {at_rest} ({failed_rest} "
              f"failed, {rest:.1%} lifted)")  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:])
