"""One summary of a run made in parts (the same client, seeds split among processes side by side)::

    PYTHONPATH=. .venv/bin/python studies/merge_runs.py OUT.json PART.json [PART.json ...]

Cluttered tables (``summary_clutter.json`` parts) are summarised anew from their tables' records
(:func:`clients.baxter_sim.clutter.summarise_tables`); one-object runs (``summary.json`` parts) from their
episodes (:func:`clients.robot_client.summarise`). The context (model, gripper, options) is the first part's, and
every part must have the same; the seeds must not overlap. Either venv runs it (the clients' modules it imports
need no robosuite).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from clients.baxter_sim.clutter import Attempt, Table, summarise_tables
from clients.robot_client import Episode, summarise

#: Fields of a summary that come from the client's options, not from the episodes.
CONTEXT = ("service", "model", "gripper", "finger_ranges", "selection", "top_k", "poll_policy", "separate_touching",
           "exclude_failed", "objects_per_scene", "max_objects", "attempts_per_table")  # fmt: skip


def merged(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """The summary of ``parts`` together (see the module docstring)."""
    context = {key: parts[0][key] for key in CONTEXT if key in parts[0]}
    for part in parts[1:]:
        differing = [key for key in CONTEXT if part.get(key) != parts[0].get(key) and key != "service"]
        if differing:
            raise SystemExit(f"the parts differ in {differing}")
    if "per_table" in parts[0]:
        tables = []
        for part in parts:
            for record in part["per_table"]:
                fields = {k: v for k, v in record.items() if k not in ("kinds", "cleared", "attempts")}
                tables.append(Table(**fields, attempts=[Attempt(**a) for a in record["attempts"]]))
        seeds = [t.seed for t in tables]
        result = summarise_tables(tables, **context)
    else:
        episodes = [Episode(**e) for part in parts for e in part["per_episode"]]
        seeds = [e.seed for e in episodes]
        result = summarise(episodes, **context)
    if len(set(seeds)) != len(seeds):
        raise SystemExit("the parts' seeds overlap")
    return result


def main(out: str, paths: list[str]) -> None:
    summary = merged([json.loads(Path(path).read_text()) for path in paths])
    Path(out).write_text(json.dumps(summary, indent=2) + "\n")
    if "per_table" in summary:
        print(f"{out}: {summary['successes']}/{summary['attempts']} attempts, {summary['tables_cleared']}/"
              f"{summary['tables']} tables cleared")  # fmt: skip
    else:
        print(f"{out}: {summary['successes']}/{summary['episodes']} lifted")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
