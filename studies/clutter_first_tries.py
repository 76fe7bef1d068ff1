"""First tries and retries on cluttered tables, by object, from the tables' records::

    PYTHONPATH=. .venv/bin/python studies/clutter_first_tries.py SUMMARY_CLUTTER_JSON [...]

An attempt is a **first try** when no earlier attempt of its table failed at the object it was judged on, else a
**retry**. Attempts without a usable answer (``no_detection``) are at no object and are left out. Boxes and
cylinders are binned by their width across the narrower horizontal axis (a box's shorter side, a cylinder's
diameter): under 4.5 cm, 4.5–5.3 cm, over 5.3 cm. Prints, over all the summaries given, the lifts per first try and
per retry, by the number of objects left on the table, and the first tries' failures by object and cause.
"""

from __future__ import annotations

import json
import sys
from collections import Counter, defaultdict
from pathlib import Path

#: Bin edges (metres) of a primitive's narrower width.
WIDTH_EDGES_M = (0.045, 0.053)


def object_label(spec: dict) -> str:
    """``spec``'s kind, with its narrower width's bin for a box or a cylinder."""
    kind = spec["kind"]
    if kind not in ("box", "cylinder"):
        return kind
    width = 2 * min(spec["size"][:2]) if kind == "box" else 2 * spec["size"][0]
    low, high = WIDTH_EDGES_M
    return f"{kind} {'<4.5' if width < low else '4.5-5.3' if width < high else '>5.3'} cm"


def tally(paths: list[str]) -> tuple[dict, Counter, Counter]:
    """(lifts and attempts by (first try or retry, objects left), first tries by object, their failures)."""
    by_context: dict[tuple[str, str], list[int]] = defaultdict(lambda: [0, 0])
    first_tries: Counter = Counter()
    first_failures: Counter = Counter()
    for path in paths:
        for table in json.loads(Path(path).read_text())["per_table"]:
            failed_at: Counter = Counter()
            for attempt in table["attempts"]:
                target = attempt.get("object")
                if attempt["cause"] == "no_detection" or target is None:
                    continue
                lifted = attempt["cause"] == "success"
                retry = failed_at[target] > 0
                left = "alone" if attempt["on_table"] == 1 else f"{attempt['on_table']} on the table"
                entry = by_context["retry" if retry else "first try", left]
                entry[0], entry[1] = entry[0] + lifted, entry[1] + 1
                if not retry:
                    label = object_label(table["objects"][target])
                    first_tries[label] += 1
                    if not lifted:
                        first_failures[label, attempt["cause"]] += 1
                if not lifted:
                    failed_at[target] += 1
    return by_context, first_tries, first_failures


def main(paths: list[str]) -> None:
    by_context, first_tries, first_failures = tally(paths)
    for key in sorted(by_context):
        lifts, attempts = by_context[key]
        print(f"{key[0]:9s} {key[1]:17s} {lifts:4d}/{attempts:<4d} = {lifts / attempts:.1%}")
    for kind in ("first try", "retry"):
        lifts = sum(v[0] for k, v in by_context.items() if k[0] == kind)
        attempts = sum(v[1] for k, v in by_context.items() if k[0] == kind)
        print(f"{kind}: {lifts}/{attempts} = {lifts / attempts:.1%}")
    print("first tries' failures, by object (first tries at it) and cause:")
    for (label, cause), count in sorted(first_failures.items(), key=lambda item: (-item[1], item[0])):
        print(f"  {label:18s} ({first_tries[label]:3d}) {cause:12s} {count}")


if __name__ == "__main__":
    main(sys.argv[1:])
