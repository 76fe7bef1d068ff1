"""The robot side's tuning runs: ``python -m clients.baxter_sim.tune --service URL --seeds 1001,1017,1040-1049
[--set clients.legacy_selection.WIDTH_WEIGHT=0.5 …] [--out FILE.json]``.

Runs the given seeds as :mod:`clients.robot_client` does (robot selection, top 20), with module constants of the
robot side replaced for this run only (``--set module.CONSTANT=number``, repeatable), and writes one row per
seed. Only the tuning seeds :data:`TUNING_SEEDS` are accepted: the seeds that report a result (0–29 and those
of ``reports/sim/``) and those collected for training (1200–9999; 1100–1199 became tuning seeds on 2026-12-25,
never collected) must never choose a constant (``reports/sim/tuning/README.md``).
"""

from __future__ import annotations

import argparse
import importlib
import json
from pathlib import Path

TUNING_SEEDS = range(1000, 1200)
#: The modules whose constants ``--set`` may replace.
TUNABLE_MODULES = ("clients.legacy_selection", "clients.baxter_sim.grasping")


def parse_seeds(text: str) -> list[int]:
    """``"1001,1017,1040-1049"`` → the seeds, each in :data:`TUNING_SEEDS`; ``ValueError`` otherwise."""
    seeds: list[int] = []
    for part in text.split(","):
        low, _, high = part.strip().partition("-")
        seeds += list(range(int(low), int(high or low) + 1))
    outside = [s for s in seeds if s not in TUNING_SEEDS]
    if not seeds or outside:
        span = f"{TUNING_SEEDS.start}–{TUNING_SEEDS.stop - 1}"
        raise ValueError(f"tuning seeds must lie in {span}, got {outside or text}")
    return seeds


def apply_setting(text: str) -> tuple[str, float]:
    """``"module.CONSTANT=number"``: sets an existing upper-case numeric constant of a :data:`TUNABLE_MODULES`
    module (an int or float, never a bool, tuple or mapping such as ``CAUSES``)."""
    name, _, value = text.partition("=")
    module_name, _, attribute = name.rpartition(".")
    if module_name not in TUNABLE_MODULES or not attribute.isupper():
        raise ValueError(f"--set takes MODULE.CONSTANT=NUMBER with MODULE one of {TUNABLE_MODULES}, got {text!r}")
    module = importlib.import_module(module_name)
    if not hasattr(module, attribute):
        raise ValueError(f"{module_name} has no constant {attribute}")
    current = getattr(module, attribute)
    if isinstance(current, bool) or not isinstance(current, int | float):
        raise ValueError(f"{module_name}.{attribute} is not a number ({type(current).__name__}): it cannot be tuned")
    setattr(module, attribute, float(value))
    return name, float(value)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m clients.baxter_sim.tune", description=__doc__.split("\n\n")[0])
    parser.add_argument("--service", default="http://127.0.0.1:8000")
    parser.add_argument("--seeds", required=True, help="e.g. 1001,1017,1040-1049 (tuning seeds only)")
    parser.add_argument("--set", action="append", default=[], metavar="MODULE.CONSTANT=NUMBER")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
        settings = dict(apply_setting(item) for item in args.set)
    except ValueError as error:
        parser.error(str(error))

    from clients.baxter_sim.scene import BaxterScene
    from clients.grasp_client import GraspClient
    from clients.robot_client import PollPolicy, run_episode

    rows = []
    with BaxterScene(seeds[0]) as scene, GraspClient(args.service) as client:
        for seed in seeds:
            episode = run_episode(scene, client, seed, PollPolicy(), selection="legacy", top_k=20)
            print(episode.line(), flush=True)
            rows.append(
                {
                    "seed": seed,
                    "kind": episode.kind,
                    "cause": episode.cause,
                    "opening_m": episode.opening_m,
                    "chosen": episode.chosen,
                    "outcome": episode.outcome,
                }
            )
    lifted = sum(row["cause"] == "success" for row in rows)
    print(f"lifted {lifted}/{len(rows)} with {settings or 'the committed constants'}")
    if args.out is not None:
        args.out.write_text(json.dumps({"settings": settings, "lifted": lifted, "episodes": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
