"""What the simulator probes share: tuning seeds only, and one service with one scene of cluttered tables.

The probes (``stall_probe.py``, ``slip_probe.py``, ``grasp_height_probe.py``, ``lift_trace_probe.py``,
``touching_answer_probe.py``, ``collision_probe.py``) run in the simulator's venv and import this module as a
sibling (the script's own folder is on ``sys.path``).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from clients.baxter_sim import clutter
from clients.baxter_sim.scene import BaxterScene
from clients.baxter_sim.tune import TUNING_SEEDS
from clients.grasp_client import GraspClient
from clients.robot_client import PollPolicy, spawned_service

#: Objects on each probed table.
OBJECTS = 3


def require_tuning_seeds(seeds: Sequence[int]) -> None:
    """Refuse (``SystemExit``) an empty list or any seed outside the simulator's tuning seeds: a probe looks at
    what it runs, so it must never see a seed that a reported figure is measured on."""
    outside = [seed for seed in seeds if seed not in TUNING_SEEDS]
    if not seeds or outside:
        raise SystemExit(f"tuning seeds only ({TUNING_SEEDS.start}–{TUNING_SEEDS.stop - 1}); got {outside or 'none'}")


@contextmanager
def tuning_tables(seeds: Sequence[int], objects: int = OBJECTS) -> Iterator[tuple[GraspClient, BaxterScene]]:
    """A service on the default model (spawned) and its client, and a scene of ``objects`` objects a table, built
    for the first of ``seeds`` (each checked by :func:`require_tuning_seeds`); the scene is closed on the way out."""
    require_tuning_seeds(seeds)
    with spawned_service() as url:
        scene = BaxterScene(seeds[0], objects_per_scene=objects)
        try:
            yield GraspClient(url, timeout=60.0), scene
        finally:
            scene.close()


def recorded_answers() -> list[Any]:
    """Every grasp the client's :meth:`GraspClient.grasp` answers from now on, its best as the client reads it
    (appended as each answer comes; the method is wrapped in place, for a probe's one run)."""
    answers: list[Any] = []
    ask = GraspClient.grasp

    def recording_ask(self: GraspClient, *args: Any, **kwargs: Any) -> Any:
        result = ask(self, *args, **kwargs)
        answers.append(result.best)
        return result

    GraspClient.grasp = recording_ask  # type: ignore[method-assign]
    return answers


def clear_tables(seeds: Sequence[int], attempts: int) -> None:
    """Clear each of ``seeds``' tables with the client's defaults, at most ``attempts`` attempts each (in one
    :func:`tuning_tables`), printing ``table SEED`` before and its objects and attempts after, to stdout: the
    probes that watch the simulator while a table is cleared (their hooks installed first)."""
    with tuning_tables(seeds) as (client, scene):
        for seed in seeds:
            print(f"table {seed}", flush=True)
            table = clutter.clear_table(scene, client, seed, PollPolicy(), max_attempts=attempts)
            print(f"  objects {[spec.kind for spec in scene.object_specs]}; attempts "
                  f"{[(a.kind, a.cause) for a in table.attempts]}", flush=True)  # fmt: skip
