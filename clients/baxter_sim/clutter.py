"""Clearing a cluttered table: ``clear_table(scene, client, seed, policy)``, and the summary of many tables.

``python -m clients.robot_client --objects-per-scene N --selection service …`` (N in 2..4) runs one table per seed.
A **table** is reset to its seed (N objects, each beside another: :mod:`clients.baxter_sim.objects`), then, until
no object is left on it or :data:`ATTEMPTS_PER_OBJECT` × N attempts are used, an **attempt**:

1. capture, and ``POST /grasp`` (``max_objects`` = N unless told; polled as a single-object episode is,
   :func:`clients.robot_client.poll`); with ``exclude_failed`` (the default, adopted in
   ``reports/studies/exclude_failed_span/``), the request's ``exclude`` holds the rectangles of this table's failed
   attempts so far (asked again about a table its last try left as it was, the service would answer the grasp that
   just failed: the robot knows what it tried, the service is stateless), and with ``separate_touching`` the
   service splits the objects that touch (:mod:`app.core.touching`; off by default: it did not clear its study's
   bar, ``reports/studies/clutter_retry/``, nor with the service's ``GRASP_UNSEEN_VETO``,
   ``reports/studies/unseen_veto/``); with ``avoid_failed`` (off by default, ``reports/studies/avoid_failed/``)
   its ``avoid`` holds a disc around each of those grasps' centres, half the gripper's widest opening in radius,
   so that the service answers another object first and comes back to the failed one when nothing else is
   executable. No usable answer after the polls is a ``no_detection`` attempt;
2. execute the service's best pose (``pose_base``) and judge which object, if any, was lifted and held
   (:mod:`clients.baxter_sim.grasping`: a neighbour pushed or knocked over on the way down is a ``collision``);
3. an object lifted and held is **teleported off the table** once judged (the scene's ``put_aside``), not carried;
   then both grippers open and both arms go back to their park, out of the camera's view (``park``).

A failed attempt may have pushed objects: the next capture sees them where they are. An object that leaves the
table without being lifted (pushed off) is counted as fallen, not removed; a table is **cleared** when every object
on it was lifted and put aside.

The summary (:func:`summarise_tables`, ``summary_clutter.json``): grasp success per attempt with its 95 % Wilson
interval (the issue's figure: an attempt without a usable answer counts as a failed one), and per attempt that
executed a grasp (``success_per_executed_attempt``), the share of tables cleared, attempts per object removed and
per table, failures by cause, objects by kind, the service's p50 / p90 latency, and a record per table (seed,
objects, gaps, every attempt with its outcome and object). Per table one PNG (``table_SSSS.png``): every
attempt's frame with the executed rectangle, and the table as the last attempt left it.
"""

from __future__ import annotations

import json
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from clients.baxter_sim.scene import DEFAULT_FINGER_RANGES, PAD_SPAN_M
from clients.grasp_client import GraspClient
from clients.robot_client import GRIPPER, PollPolicy, draw_grasp, poll, rss_mb, rss_summary, select, wilson_interval

#: Attempts a table is given per object on it.
ATTEMPTS_PER_OBJECT = 2
#: The mosaic's tiles (pixels: half the head camera's frame) and how many a row holds.
TILE_WIDTH, TILE_HEIGHT, TILES_PER_ROW = 320, 240, 4
#: Two objects this close (metres, between collision geoms) at the table's reset touch or nearly touch.
TOUCHING_M = 0.006


class ClutterScene(Protocol):
    """What a table needs of a robot (the simulated Baxter of several objects, or a test's fake)."""

    @property
    def object_specs(self) -> tuple[Any, ...]: ...  # each with ``.kind`` and ``.to_json()``
    def reset(self, seed: int) -> Any: ...
    def capture(self) -> Any: ...  # (rgb, depth_m, intrinsics, camera_to_base)
    def execute(self, pose_base: Any, opening_m: float) -> Any: ...  # ``.cause``, ``.lifted``, ``.judged``
    def put_aside(self, indices: list[int]) -> None: ...
    def park(self) -> None: ...
    def on_table(self) -> list[int]: ...
    def neighbour_gaps_m(self) -> list[float]: ...


@dataclass
class Attempt:
    """One try at a table. ``number`` counts from 1; ``on_table`` objects were left before it; ``cause`` is one of
    the outcome causes (``no_detection`` without a usable answer); ``object`` the index (in the table's objects) of
    the one lifted, else the one aimed at, and ``kind`` its kind; ``removed`` the objects put aside after it;
    ``excluded`` how many rectangles (earlier failures) the request told the service not to answer; ``checks`` the
    service's checks of the grasp executed (the API's ``checks``, ``vetoed`` included; empty without an answer);
    ``touching_split`` the answer's (whether the service split touching objects for it; ``None`` without one);
    ``avoided`` how many discs (around earlier failures) the request sent as ``avoid``, and ``avoid`` what the
    answer says they did (``None`` when none were sent or there was no answer)."""

    number: int
    on_table: int
    cause: str = "no_detection"
    object: int | None = None
    kind: str | None = None
    removed: list[int] = field(default_factory=list)
    polls: int = 0
    waits: list[str] = field(default_factory=list)
    latency_ms: float | None = None
    probability: float | None = None
    opening_m: float | None = None
    outcome: dict[str, Any] = field(default_factory=dict)
    excluded: int = 0
    checks: dict[str, Any] = field(default_factory=dict)
    touching_split: str | None = None
    avoided: int = 0
    avoid: str | None = None

    def line(self) -> str:
        what = "-" if self.object is None else f"{self.object} {self.kind}"
        detail = self.outcome.get("detail") or "; ".join(self.waits[-1:])
        return f"  attempt {self.number}: {self.cause:12s} object {what:12s} {detail}"


@dataclass
class Table:
    """One table's record: ``objects`` their specs (the order of the scene's objects), ``gaps_m`` each one's
    distance (metres, collision geoms) to its nearest neighbour at the reset, the attempts in order; at the end
    ``removed`` (lifted and put aside), ``left`` (still on the table) and ``fell`` (off it, never lifted)."""

    seed: int
    objects: list[dict[str, Any]]
    gaps_m: list[float] = field(default_factory=list)
    attempts: list[Attempt] = field(default_factory=list)
    removed: list[int] = field(default_factory=list)
    left: list[int] = field(default_factory=list)
    fell: list[int] = field(default_factory=list)
    table_s: float = 0.0
    rss_mb: float | None = None

    @property
    def kinds(self) -> list[str]:
        return [str(o["kind"]) for o in self.objects]

    @property
    def cleared(self) -> bool:
        return len(self.removed) == len(self.objects)

    def line(self) -> str:
        causes = ", ".join(a.cause for a in self.attempts)
        return (
            f"seed {self.seed:4d} {'+'.join(self.kinds):28s} removed {len(self.removed)}/{len(self.objects)} in "
            f"{len(self.attempts)} attempts ({causes}) {self.table_s:.1f} s"
        )

    def to_json(self) -> dict[str, Any]:
        return {**asdict(self), "kinds": self.kinds, "cleared": self.cleared}


def clear_table(
    scene: ClutterScene,
    client: GraspClient,
    seed: int,
    policy: PollPolicy,
    *,
    sleep: Callable[[float], None] = time.sleep,
    out: Path | None = None,
    top_k: int = 1,
    max_objects: int | None = None,
    max_attempts: int | None = None,
    separate_touching: bool = False,
    exclude_failed: bool = True,
    gripper: str = GRIPPER,
    before_grasp: Callable[[int, Any, Any, list], None] | None = None,
    avoid_failed: bool = False,
) -> Table:
    """Reset to ``seed`` and try until the table is empty or ``max_attempts`` (default :data:`ATTEMPTS_PER_OBJECT`
    per object) are used; see the module's docstring. ``out``: where the table's PNG goes; ``separate_touching``
    and ``exclude_failed``: see the module's docstring; ``gripper``: as :func:`clients.robot_client.ask` sends it;
    ``before_grasp(number, capture, result, excluded)``: called at each attempt once the service has answered
    (``result`` ``None`` without a usable answer; ``excluded`` the rectangles the request sent as ``exclude``),
    before anything is executed (``studies/paired_states.py`` tries another
    service's grasp on the same table state there); ``avoid_failed``: see the module's docstring."""
    start = time.perf_counter()
    scene.reset(seed)
    specs = list(scene.object_specs)
    table = Table(seed=seed, objects=[spec.to_json() for spec in specs])
    table.gaps_m = [round(float(gap), 4) for gap in scene.neighbour_gaps_m()]
    tiles: list[NDArray[np.uint8]] = []
    failed: list[tuple[float, float, float, float, float]] = []  # the rectangles of this table's failed attempts
    avoided: list[tuple[float, float, float]] = []  # with avoid_failed: a disc around each of them
    for number in range(1, (max_attempts or ATTEMPTS_PER_OBJECT * len(specs)) + 1):
        left = scene.on_table()
        if not left:
            break
        excluding = list(failed) if exclude_failed else []
        result, capture, polls, waits = poll(
            scene,
            client,
            scene.capture(),
            policy,
            sleep=sleep,
            top_k=top_k,
            max_objects=max_objects or len(specs),
            exclude=excluding or None,
            separate_touching=separate_touching,
            gripper=gripper,
            avoid=list(avoided) or None,
        )
        if before_grasp is not None:
            before_grasp(number, capture, result, excluding)
        attempt = Attempt(
            number=number, on_table=len(left), polls=polls, waits=waits, excluded=len(excluding), avoided=len(avoided)
        )
        corners = None
        if result is not None:
            chosen = select(capture, result, "service")
            corners = result.best.executed.corners
            attempt.checks = dict(result.best.checks or {})
            attempt.touching_split = result.raw.get("touching_split")
            attempt.avoid = result.raw.get("avoid")
            attempt.latency_ms, attempt.probability, attempt.opening_m = (
                result.latency_ms,
                chosen.probability,
                chosen.opening_m,
            )
            outcome = scene.execute(chosen, chosen.opening_m)
            attempt.cause, attempt.outcome = str(outcome.cause), outcome.to_json()
            # A scene of one object judges that one, and says no more (grasping's Outcome): its index is 0.
            attempt.object = 0 if outcome.judged is None else int(outcome.judged)
            attempt.kind = specs[attempt.object].kind
            if attempt.cause == "success":
                attempt.removed = [0] if outcome.lifted is None else [int(k) for k in outcome.lifted]
                scene.put_aside(attempt.removed)
                table.removed += attempt.removed
            else:
                failed.append(result.best.rectangle)
                if avoid_failed:
                    avoided.append(avoid_disc(capture, result.best.executed, half_opening_m(gripper)))
            scene.park()
        table.attempts.append(attempt)
        if out is not None:
            tiles.append(_tile(capture[0], corners, f"{number}: {attempt.cause} {attempt.kind or ''}"))
    table.left = scene.on_table()
    table.fell = [k for k in range(len(specs)) if k not in table.removed and k not in table.left]
    table.table_s = time.perf_counter() - start
    if out is not None:
        tiles.append(_tile(scene.capture()[0], None, f"after: {len(table.left)} left"))
        write_mosaic(out / f"table_{seed:04d}.png", tiles)
    table.rss_mb = rss_mb()
    return table


def half_opening_m(gripper: str) -> float:
    """Half the widest opening (metres) of ``gripper`` (the JSON the requests send), or of Baxter's electric
    gripper when it names a preset (the simulated fingers' span under the scene's default ranges)."""
    text = gripper.strip()
    widest = json.loads(text)["max_opening_m"] if text.startswith("{") else PAD_SPAN_M[DEFAULT_FINGER_RANGES][1]
    return 0.5 * float(widest)


def avoid_disc(capture: Any, grasp: Any, radius_m: float) -> tuple[float, float, float]:
    """The disc (x, y, radius_px; frame pixels) of ``radius_m`` around ``grasp``'s centre (a rectangle with ``x``,
    ``y``), the radius in pixels at the depth there (the median of the valid depths within 3 pixels, else of the
    frame's), through ``capture``'s intrinsics."""
    _, depth_m, intrinsics, _ = capture
    depth = np.asarray(depth_m, dtype=np.float64)
    h, w = depth.shape
    c, r = round(float(grasp.x)), round(float(grasp.y))
    patch = depth[max(0, r - 3) : min(h, r + 4), max(0, c - 3) : min(w, c + 4)]
    valid = patch[np.isfinite(patch) & (patch > 0)]
    if valid.size == 0:
        valid = depth[np.isfinite(depth) & (depth > 0)]
    fx = float(intrinsics[0])
    return float(grasp.x), float(grasp.y), fx * radius_m / float(np.median(valid))


def _tile(rgb: NDArray[np.uint8], corners: NDArray[np.float64] | None, label: str) -> NDArray[np.uint8]:
    """One attempt's frame (BGR) at :data:`TILE_WIDTH` × :data:`TILE_HEIGHT`, its rectangle drawn, labelled."""
    frame = draw_grasp(rgb, corners) if corners is not None else cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    tile = cv2.resize(frame, (TILE_WIDTH, TILE_HEIGHT), interpolation=cv2.INTER_AREA)
    (width, height), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
    cv2.rectangle(tile, (0, 0), (width + 10, height + 10), (255, 255, 255), cv2.FILLED)  # legible on the floor
    cv2.putText(tile, label, (5, height + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return np.asarray(tile, dtype=np.uint8)


def write_mosaic(path: Path, tiles: list[NDArray[np.uint8]]) -> None:
    """The tiles in rows of :data:`TILES_PER_ROW` (white where a row is short), as one PNG."""
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = -(-len(tiles) // TILES_PER_ROW)
    columns = min(len(tiles), TILES_PER_ROW)
    canvas = np.full((rows * TILE_HEIGHT, columns * TILE_WIDTH, 3), 255, np.uint8)
    for k, tile in enumerate(tiles):
        row, column = divmod(k, TILES_PER_ROW)
        canvas[row * TILE_HEIGHT : (row + 1) * TILE_HEIGHT, column * TILE_WIDTH : (column + 1) * TILE_WIDTH] = tile
    cv2.imwrite(str(path), canvas, [cv2.IMWRITE_PNG_COMPRESSION, 9])


def run_tables(
    scene: ClutterScene,
    client: GraspClient,
    seeds: list[int],
    policy: PollPolicy,
    out: Path | None,
    *,
    top_k: int = 1,
    max_objects: int | None = None,
    separate_touching: bool = False,
    exclude_failed: bool = True,
    gripper: str = GRIPPER,
    avoid_failed: bool = False,
) -> list[Table]:
    """One table per seed, with a log line per table and per attempt."""
    tables: list[Table] = []
    with tqdm(seeds, unit="table", file=sys.stderr) as bar:
        for seed in bar:
            table = clear_table(
                scene,
                client,
                seed,
                policy,
                out=out,
                top_k=top_k,
                max_objects=max_objects,
                separate_touching=separate_touching,
                exclude_failed=exclude_failed,
                gripper=gripper,
                avoid_failed=avoid_failed,
            )
            tables.append(table)
            tqdm.write(table.line())
            for attempt in table.attempts:
                tqdm.write(attempt.line())
            bar.set_postfix(cleared=f"{sum(t.cleared for t in tables)}/{len(tables)}")
    return tables


def _ratio(numerator: float, denominator: float) -> float | None:
    return numerator / denominator if denominator else None


def summarise_tables(tables: list[Table], **context: Any) -> dict[str, Any]:
    """The figures of a run of tables (see the module's docstring); ``context`` is copied in as it is."""
    attempts = [a for t in tables for a in t.attempts]
    successes = sum(a.cause == "success" for a in attempts)
    executed = [a for a in attempts if a.cause != "no_detection"]  # a grasp was executed
    cleared = sum(t.cleared for t in tables)
    removed = sum(len(t.removed) for t in tables)
    latencies = [a.latency_ms for a in attempts if a.latency_ms is not None]
    kinds: dict[str, dict[str, int]] = {}
    for t in tables:
        for k, kind in enumerate(t.kinds):
            entry = kinds.setdefault(kind, {"objects": 0, "removed": 0, "attempts": 0, "successes": 0})
            entry["objects"] += 1
            entry["removed"] += k in t.removed
    for a in attempts:
        if a.kind is not None:
            kinds[a.kind]["attempts"] += 1
            kinds[a.kind]["successes"] += a.cause == "success"
    gaps = [min(t.gaps_m) for t in tables if t.gaps_m]
    return {
        **context,
        "tables": len(tables),
        "seeds": [t.seed for t in tables],
        "attempts": len(attempts),
        "successes": successes,
        "success_per_attempt": _ratio(successes, len(attempts)),
        "success_per_attempt_95ci_wilson": [round(v, 4) for v in wilson_interval(successes, len(attempts))],
        "executed_attempts": len(executed),
        "success_per_executed_attempt": _ratio(successes, len(executed)),
        "tables_cleared": cleared,
        "tables_cleared_share": _ratio(cleared, len(tables)),
        "tables_cleared_95ci_wilson": [round(v, 4) for v in wilson_interval(cleared, len(tables))],
        "objects": sum(len(t.objects) for t in tables),
        "objects_removed": removed,
        "objects_fell_off": sum(len(t.fell) for t in tables),
        "objects_left": sum(len(t.left) for t in tables),
        "attempts_per_object_removed": _ratio(len(attempts), removed),
        "attempts_per_table_mean": _ratio(len(attempts), len(tables)),
        "failures_by_cause": dict(Counter(a.cause for a in attempts if a.cause != "success")),
        "split_fallback_attempts": sum(a.touching_split == "fallback" for a in attempts),
        "split_fallback_successes": sum(a.touching_split == "fallback" and a.cause == "success" for a in attempts),
        "touching_split_attempts": dict(Counter(a.touching_split for a in attempts if a.touching_split)),
        "by_kind": dict(sorted(kinds.items())),
        "tables_with_touching_pair": sum(gap <= TOUCHING_M for gap in gaps),
        "nearest_gap_m_p50": float(np.median(gaps)) if gaps else None,
        "grasp_latency_ms_p50": float(np.median(latencies)) if latencies else None,
        "grasp_latency_ms_p90": float(np.percentile(latencies, 90)) if latencies else None,
        "table_s_p50": float(np.median([t.table_s for t in tables])) if tables else None,
        "rss_mb": rss_summary([t.rss_mb for t in tables]),
        "per_table": [t.to_json() for t in tables],
    }
