"""The robot side's polling loop: capture a frame, ask the grasp service, execute the answer, record what happened.

``python -m clients.robot_client --service http://127.0.0.1:8000 --episodes 30 --seed 0 --out reports/sim``
runs episodes on the simulated Baxter (:mod:`clients.baxter_sim`, in the sim's venv), seeds ``seed … seed + n − 1``;
``--spawn-service`` starts the service on its default model first (the repository's ``.venv``), for ``make demo``.

Each episode: reset, capture, ``POST /grasp`` (intrinsics, ``camera_to_base``, the gripper: :data:`GRIPPER`),
choose the grasp (``--selection``), execute it, record the outcome.

``--selection service`` (the default) executes the service's own best pose (``pose_base``) as it comes: the service
re-centres its grasps on the object, checks them against the gripper and vetoes what it cannot execute.
``--selection robot`` asks for the top ``--top-k`` and takes the first the robot can reach
(:mod:`clients.grasp_selection`: what only a robot knows, its base frame and reach); ``--selection legacy`` is the
demo client's earlier re-ranking of the top-k by its own centring rule (:mod:`clients.legacy_selection`), kept as
the baseline the service's ranking is compared with.

While the service is down, finds no object, answers without a pose or with every candidate vetoed for the gripper
(its best's ``checks.vetoed``: a robot does not execute what the service says it cannot), or gives a probability
below ``--min-probability``, the client waits and polls again with a bounded exponential backoff (:class:`PollPolicy`);
after the last poll the episode is a ``no_detection``. No service error ends the run. Per episode: a log line, a
PNG of the camera frame with the chosen rectangle and one after the lift; at the end ``summary.json`` (success
rate with a 95 % Wilson interval, failures by cause and by object kind, p50 grasp latency, the selection used, the
process's resident memory per episode).

``--objects-per-scene N`` (2..4; 1, the default, is the episode above) makes each seed a cluttered table to clear:
N objects, each beside another, tried one grasp at a time with the service's own pose until the table is empty or
2 N attempts are used (:mod:`clients.baxter_sim.clutter`); the run writes ``summary_clutter.json`` (success per
attempt, tables cleared, attempts per object, failures by cause, a record per table) and a PNG per table.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from clients.baxter_sim.objects import MAX_OBJECTS_PER_SCENE
from clients.baxter_sim.scene import ARM_TRACKINGS, DEFAULT_ARM_TRACKING, DEFAULT_FINGER_RANGES, FINGER_RANGES
from clients.errors import GraspClientError, NoGraspFound, RequestRejected, ServiceUnavailable
from clients.grasp_client import GraspClient, GraspResult, RetryPolicy
from clients.grasp_results import Grasp
from clients.grasp_selection import ChosenGrasp, choose
from clients.legacy_selection import choose_by_centring

REPO_ROOT = Path(__file__).resolve().parents[1]
#: The simulated Baxter's gripper as its fingers really move: robosuite's Rethink gripper (``rethink_gripper.xml``)
#: gives each finger's position actuator the other finger's control range, so a finger travels only where the two
#: ranges overlap, ±0.0115 m: the pads stand 0.0134–0.0596 m apart, not the 0.0145–0.079 m of the joints' range
#: that the ``rethink_electric`` preset takes (``clients/baxter_sim/selfcheck.py`` measures it; a test holds it).
SIM_GRIPPER = '{"max_opening_m": 0.0596, "plate_width_m": 0.008, "finger_depth_m": 0.075, "min_opening_m": 0.0134}'
#: The same gripper with each finger given its own joint's control range (``--finger-ranges joints``,
#: :data:`clients.baxter_sim.scene.FINGER_RANGES`; the self-check measures it too): the pads stand 0.0144–0.0786 m
#: apart, about the ``rethink_electric`` preset's span.
SIM_GRIPPER_JOINT_RANGES = (
    '{"max_opening_m": 0.0786, "plate_width_m": 0.008, "finger_depth_m": 0.075, "min_opening_m": 0.0144}'
)
#: :data:`SIM_GRIPPER` with its hand (what comes down above the fingers), from ``rethink_gripper.xml``: the gripper
#: base's collision cylinder lies along the closing axis, 10 cm long and 5.8 cm across (centred 4 mm off the fingers'
#: plane, so 6.6 cm is taken), and the fingers' root bars reach 5.2 cm out along it; the cylinder's lowest point is
#: 5.4 cm above the fingertips. Sent by ``studies/paired_states.py --b-gripper`` for the hand's check
#: (``app/core/hand_volume.py``); not the default until a study adopts it.
SIM_GRIPPER_WITH_HAND = (
    SIM_GRIPPER[:-1] + ', "hand_length_m": 0.104, "hand_width_m": 0.066, "hand_above_tips_m": 0.054}'
)


def sim_gripper(finger_ranges: str) -> str:
    """The gripper JSON the simulated Baxter sends by default: what its fingers span under ``finger_ranges``."""
    if finger_ranges not in FINGER_RANGES:
        raise ValueError(f"finger_ranges must be one of {FINGER_RANGES}, got {finger_ranges!r}")
    return SIM_GRIPPER_JOINT_RANGES if finger_ranges == "joints" else SIM_GRIPPER


#: What every request sends unless ``--gripper`` says otherwise: the gripper this robot has, its fingers ranged as
#: :data:`clients.baxter_sim.scene.DEFAULT_FINGER_RANGES` (Baxter's own span, ``reports/studies/baxter_span_paired/``).
#: The default model's execution stage (v0009) was fitted on tries made with :data:`SIM_GRIPPER`
#: (``reports/studies/true_span/``): it reads the width as a fraction of the opening.
GRIPPER = sim_gripper(DEFAULT_FINGER_RANGES)
SELECTIONS = ("robot", "service", "legacy")


#: Rectangles asked for when the robot chooses: the service's top probabilities on one object differ by a percent
#: or two, so its top 20 hold several positions and angles to choose from.
ROBOT_TOP_K = 20


class Scene(Protocol):
    """What the loop needs of a robot (the simulated Baxter, or a test's fake)."""

    def reset(self, seed: int) -> Any: ...  # returns the episode's object spec (with ``.kind``)
    def capture(self) -> Any: ...  # (rgb, depth_m, intrinsics, camera_to_base)
    def execute(self, pose_base: Any, opening_m: float) -> Any: ...  # an outcome with ``.cause``, ``.to_json()``
    def render(self) -> NDArray[np.uint8]: ...


#: What the probability floor reads (:class:`PollPolicy`).
FLOORS = ("probability", "execution")


@dataclass(frozen=True)
class PollPolicy:
    """Up to ``polls`` asks per episode; before poll k + 1 a wait of min(``cap_s``, ``base_s`` · 2^k) seconds.
    A grasp whose probability is under ``min_probability`` counts as no answer: its ``probability`` (``floor`` =
    ``"probability"``, the default), or its :attr:`~clients.grasp_results.Grasp.success_probability`
    (``"execution"``: the service's estimate that this gripper lifts it, where the service gives one).
    ``send_floor``: with the ``"probability"`` floor, send it with every request as ``min_probability``, so the
    service answers its best grasp at or above it rather than one this policy refuses (off by default: every run
    reported before it was made without)."""

    polls: int = 4
    base_s: float = 1.0
    cap_s: float = 8.0
    min_probability: float = 0.05
    floor: str = "probability"
    send_floor: bool = False

    def __post_init__(self) -> None:
        if self.polls < 1 or self.base_s < 0 or self.cap_s < 0 or not 0 <= self.min_probability <= 1:
            raise ValueError(f"need polls ≥ 1, non-negative waits and a probability in [0, 1], got {self}")
        if self.floor not in FLOORS:
            raise ValueError(f"floor must be one of {FLOORS}, got {self.floor!r}")

    @property
    def floor_sent(self) -> float | None:
        """The ``min_probability`` each request sends (``None``: none; see ``send_floor``)."""
        if self.send_floor and self.floor == "probability" and self.min_probability > 0:
            return self.min_probability
        return None

    def probability(self, grasp: Grasp) -> float:
        """What the floor compares: the grasp's ``probability`` or its ``success_probability``."""
        return grasp.success_probability if self.floor == "execution" else grasp.probability

    def wait_s(self, poll: int) -> float:
        return min(self.cap_s, self.base_s * 2.0**poll)


@dataclass
class Episode:
    """One episode's record: ``cause`` one of the outcome causes; ``polls`` the asks it took; ``waits`` why each
    unanswered poll waited; ``latency_ms`` the answered request's round trip; ``touching_split`` the answer's
    (whether the service split touching objects for it; ``None`` without an answer)."""

    seed: int
    kind: str
    cause: str = "no_detection"
    polls: int = 0
    waits: list[str] = field(default_factory=list)
    latency_ms: float | None = None
    probability: float | None = None
    opening_m: float | None = None
    outcome: dict[str, Any] = field(default_factory=dict)
    episode_s: float = 0.0
    selection: str = "service"
    chosen: str | None = None
    rss_mb: float | None = None
    touching_split: str | None = None

    def line(self) -> str:
        probability = "-" if self.probability is None else f"{self.probability:.2f}"
        latency = "-" if self.latency_ms is None else f"{self.latency_ms:.0f} ms"
        detail = self.outcome.get("detail") or "; ".join(self.waits[-1:])
        return (
            f"seed {self.seed:4d} {self.kind:8s} {self.cause:12s} p={probability} latency={latency} "
            f"polls={self.polls} {self.episode_s:.1f} s  {detail}"
        )


def ask(
    client: GraspClient,
    capture: Any,
    top_k: int = 1,
    max_objects: int | None = None,
    exclude: Sequence[Sequence[float]] | None = None,
    separate_touching: bool = False,
    gripper: str = GRIPPER,
    avoid: Sequence[Sequence[float]] | None = None,
    min_probability: float | None = None,
) -> GraspResult:
    """``POST /grasp`` for one capture; ``max_objects`` (objects searched at most), ``exclude`` (rectangles not
    to answer again), ``separate_touching`` (split objects that touch), ``avoid`` (discs to grasp last) and
    ``min_probability`` (the floor the service answers at or above) are sent only when given; ``gripper``: a preset
    name or the JSON the service reads (``--gripper``)."""
    rgb, depth_m, intrinsics, camera_to_base = capture
    return client.grasp(
        rgb,
        depth_m,
        intrinsics,
        camera_to_base=camera_to_base,
        gripper=gripper,
        top_k=top_k,
        max_objects=max_objects,
        exclude=exclude,
        separate_touching=separate_touching,
        avoid=avoid,
        min_probability=min_probability,
    )


def poll(
    scene: Any,
    client: GraspClient,
    capture: Any,
    policy: PollPolicy,
    *,
    sleep: Callable[[float], None] = time.sleep,
    top_k: int = 1,
    max_objects: int | None = None,
    exclude: Sequence[Sequence[float]] | None = None,
    separate_touching: bool = False,
    gripper: str = GRIPPER,
    avoid: Sequence[Sequence[float]] | None = None,
) -> tuple[GraspResult | None, Any, int, list[str]]:
    """Ask the service about ``capture`` until it gives a usable grasp or ``policy``'s polls run out, capturing
    anew before each later poll; returns ``(result or None, the capture it answered, polls, why each poll
    waited)``. ``exclude``, ``separate_touching``, ``gripper`` and ``avoid``: as :func:`ask` sends them."""
    waits: list[str] = []
    polls = 0
    for attempt in range(policy.polls):
        polls = attempt + 1
        try:
            answer = ask(
                client, capture, top_k, max_objects, exclude, separate_touching, gripper, avoid, policy.floor_sent
            )
        except ServiceUnavailable as error:
            waits.append(f"service unavailable ({error})")
        except NoGraspFound:
            waits.append("no object found")
        except RequestRejected as error:
            waits.append(f"request rejected: {error}")  # the same frame would be rejected again
            break
        except GraspClientError as error:  # a 5xx or a malformed answer: the next poll may do better
            waits.append(f"service error: {error}")
        else:
            vetoed = (answer.best.checks or {}).get("vetoed")
            if answer.pose_base is None:
                waits.append(f"no pose ({answer.pose_unavailable_reason})")
            elif vetoed:  # the service answers a vetoed grasp only when it vetoed every candidate
                waits.append(f"every candidate vetoed ({vetoed})")
            elif policy.probability(answer.best) < policy.min_probability:
                waits.append(f"probability {policy.probability(answer.best):.3f} < {policy.min_probability}")
            else:
                return answer, capture, polls, waits
        if attempt + 1 < policy.polls:
            sleep(policy.wait_s(attempt))
            capture = scene.capture()
    return None, capture, polls, waits


def select(capture: Any, result: GraspResult, selection: str) -> ChosenGrasp:
    """The grasp to execute: the service's own best pose (``service``); the first of the service's top-k that the
    robot can reach (``robot``, :mod:`clients.grasp_selection`); or the demo client's earlier re-ranking of the top-k
    by its own centring rule (``legacy``, :mod:`clients.legacy_selection`, kept as a baseline)."""
    if selection == "robot":
        return choose(capture, result)
    if selection == "legacy":
        return choose_by_centring(capture, result)
    pose = result.pose_base
    return ChosenGrasp(
        position_m=np.asarray(pose.position_m),
        closing_axis=np.asarray(pose.closing_axis),
        opening_m=float(pose.opening_m),
        index=None,
        probability=result.best.probability,
        reason="service: its best pose",
    )


def preshape_width_m(result: GraspResult, clearance_m: float, widest_m: float) -> float | None:
    """How far apart the fingers stand on the way down to the service's best grasp of ``result``: the object's width
    where the pads close (its ``checks.width_m``) and ``clearance_m`` a side, at most ``widest_m``; ``None`` (open
    fully) without a width or with no clearance asked for. The service checks the fingers fully open, so a narrower
    opening is never checked less strictly than it is executed."""
    width = (result.best.checks or {}).get("width_m")
    if clearance_m <= 0 or width is None:
        return None
    return min(widest_m, float(width) + 2 * clearance_m)


def rss_mb() -> float | None:
    """This process's resident set (MiB), from ``/proc/self/status``; ``None`` where there is none."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def run_episode(
    scene: Scene,
    client: GraspClient,
    seed: int,
    policy: PollPolicy,
    *,
    sleep: Callable[[float], None] = time.sleep,
    out: Path | None = None,
    selection: str = "service",
    top_k: int = 1,
    separate_touching: bool = False,
    gripper: str = GRIPPER,
) -> Episode:
    """Reset to ``seed``, poll the service until it gives a usable grasp (or the polls run out), choose one by
    ``selection`` (see :func:`select`), execute it; ``separate_touching`` and ``gripper`` as :func:`ask` sends
    them."""
    if selection not in SELECTIONS:
        raise ValueError(f"selection must be one of {SELECTIONS}, got {selection!r}")
    start = time.perf_counter()
    spec = scene.reset(seed)
    episode = Episode(seed=seed, kind=str(getattr(spec, "kind", "unknown")), selection=selection)
    result, capture, episode.polls, episode.waits = poll(
        scene,
        client,
        scene.capture(),
        policy,
        sleep=sleep,
        top_k=top_k,
        separate_touching=separate_touching,
        gripper=gripper,
    )
    corners = None
    if result is not None:
        chosen = select(capture, result, selection)
        corners = (result.grasps[chosen.index] if chosen.index is not None else result.best).corners
        episode.latency_ms = result.latency_ms
        episode.probability = chosen.probability
        episode.opening_m = chosen.opening_m
        episode.chosen = chosen.reason
        episode.touching_split = result.raw.get("touching_split")
        outcome = scene.execute(chosen, chosen.opening_m)
        episode.cause = str(outcome.cause)
        episode.outcome = outcome.to_json()
    episode.episode_s = time.perf_counter() - start
    if out is not None:
        write_frames(out, episode, capture, corners, scene.render() if result is not None else None)
    episode.rss_mb = rss_mb()
    return episode


def draw_grasp(rgb: NDArray[np.uint8], corners: NDArray[np.float64]) -> NDArray[np.uint8]:
    """``rgb`` with the rectangle drawn: the jaws (edges 0–1 and 2–3, Cornell order) red, the opening green."""
    image = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)
    points = np.round(corners).astype(np.int32)
    for k in range(4):
        colour = (0, 0, 255) if k % 2 == 0 else (0, 200, 0)
        cv2.line(image, tuple(map(int, points[k])), tuple(map(int, points[(k + 1) % 4])), colour, 2, cv2.LINE_AA)
    return image


def write_frames(out: Path, episode: Episode, capture: Any, corners: NDArray[np.float64] | None, after) -> None:
    """``episode_<seed>_grasp.png`` (the frame and the chosen rectangle) and ``episode_<seed>_lift.png``."""
    out.mkdir(parents=True, exist_ok=True)
    rgb = capture[0]
    frame = draw_grasp(rgb, corners) if corners is not None else cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    cv2.putText(frame, f"{episode.kind}: {episode.cause}", (10, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 2)
    cv2.imwrite(str(out / f"episode_{episode.seed:04d}_grasp.png"), frame)
    if after is not None:
        cv2.imwrite(str(out / f"episode_{episode.seed:04d}_lift.png"), cv2.cvtColor(after, cv2.COLOR_RGB2BGR))


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The 95 % Wilson score interval of a binomial proportion (sound at 0 or n successes, unlike the normal one)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarise(episodes: list[Episode], **context: Any) -> dict[str, Any]:
    n = len(episodes)
    successes = sum(e.cause == "success" for e in episodes)
    low, high = wilson_interval(successes, n)
    latencies = [e.latency_ms for e in episodes if e.latency_ms is not None]
    kinds: dict[str, dict[str, int]] = {}
    for e in episodes:
        entry = kinds.setdefault(e.kind, {"episodes": 0, "successes": 0})
        entry["episodes"] += 1
        entry["successes"] += e.cause == "success"
    return {
        **context,
        "episodes": n,
        "seeds": [e.seed for e in episodes],
        "successes": successes,
        "success_rate": successes / n if n else None,
        "success_rate_95ci_wilson": [round(low, 4), round(high, 4)],
        "failures_by_cause": dict(Counter(e.cause for e in episodes if e.cause != "success")),
        "split_fallback_episodes": sum(e.touching_split == "fallback" for e in episodes),
        "by_kind": dict(sorted(kinds.items())),
        "grasp_latency_ms_p50": float(np.median(latencies)) if latencies else None,
        "grasp_latency_ms_p90": float(np.percentile(latencies, 90)) if latencies else None,
        "episode_s_p50": float(np.median([e.episode_s for e in episodes])) if episodes else None,
        "rss_mb": rss_summary([e.rss_mb for e in episodes]),
        "per_episode": [e.__dict__ for e in episodes],
    }


def rss_summary(values: list[float | None]) -> dict[str, float] | None:
    """The sim process's resident set over the run (MiB): after the first and the last episode, the peak, and the
    growth per episode (a least-squares slope over all episodes)."""
    rss = [v for v in values if v is not None]
    if not rss:
        return None
    slope = float(np.polyfit(np.arange(len(rss)), rss, 1)[0]) if len(rss) > 1 else 0.0
    return {
        "first": round(rss[0], 1),
        "last": round(rss[-1], 1),
        "max": round(max(rss), 1),
        "per_episode": round(slope, 2),
    }


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@contextmanager
def spawned_service(timeout_s: float = 180.0, settings: Mapping[str, str] | None = None) -> Iterator[str]:
    """The service on its default model (``.venv/bin/uvicorn --factory app.main:create_app``) at a free port, once
    ``/ready`` answers 200; stopped (its own process only) on exit. ``settings``: environment variables
    (``GRASP_…``) set for it beside this process's own."""
    port = free_port()
    uvicorn = REPO_ROOT / ".venv" / "bin" / "uvicorn"
    if not uvicorn.exists():
        raise SystemExit(f"--spawn-service needs the service's venv: {uvicorn} is missing (run `make serve` once)")
    command = [str(uvicorn), "--factory", "app.main:create_app", "--host", "127.0.0.1", "--port", str(port)]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(settings or {})
    process = subprocess.Popen(command, cwd=REPO_ROOT, env={**env, "GRASP_LOG_LEVEL": "warning"})
    url = f"http://127.0.0.1:{port}"
    try:
        with GraspClient(url) as probe:
            deadline = time.monotonic() + timeout_s
            while not probe.ready():
                if process.poll() is not None:
                    raise SystemExit(f"the spawned service exited with status {process.returncode}")
                if time.monotonic() > deadline:
                    raise SystemExit(f"the spawned service was not ready within {timeout_s:.0f} s")
                time.sleep(0.5)
        yield url
    finally:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()


def run(
    scene: Scene,
    client: GraspClient,
    seeds: list[int],
    policy: PollPolicy,
    out: Path | None,
    *,
    selection: str = "service",
    top_k: int = 1,
    separate_touching: bool = False,
    gripper: str = GRIPPER,
) -> list[Episode]:
    episodes = []
    with tqdm(seeds, unit="episode", file=sys.stderr) as bar:
        for seed in bar:
            episode = run_episode(
                scene,
                client,
                seed,
                policy,
                out=out,
                selection=selection,
                top_k=top_k,
                separate_touching=separate_touching,
                gripper=gripper,
            )
            episodes.append(episode)
            tqdm.write(episode.line())
            bar.set_postfix(success=f"{sum(e.cause == 'success' for e in episodes)}/{len(episodes)}")
    return episodes


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m clients.robot_client", description=__doc__.split("\n")[0])
    parser.add_argument("--service", default="http://127.0.0.1:8000", help="the grasp service's base URL")
    parser.add_argument("--spawn-service", action="store_true", help="start the service on the default model")
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0, help="the first episode's seed (then seed + 1, …)")
    parser.add_argument("--out", type=Path, default=None, help="folder for summary.json and the PNGs")
    parser.add_argument("--min-probability", type=float, default=PollPolicy.min_probability)
    parser.add_argument(
        "--send-floor",
        action="store_true",
        help="send --min-probability with every request (min_probability), so the service answers its best grasp "
        "at or above it (with --floor probability; off by default, reports/studies/floor_sent/)",
    )
    parser.add_argument("--polls", type=int, default=PollPolicy.polls)
    parser.add_argument("--api-key", default=None)
    parser.add_argument(
        "--selection",
        choices=SELECTIONS,
        default=None,
        help="service: the service's best pose; robot: the first of the service's top-k the robot can reach; legacy: "
        "the demo client's earlier re-ranking of the top-k (a baseline) (default service; a cluttered table takes "
        "service alone)",
    )
    parser.add_argument(
        "--top-k", type=int, default=None, help="rectangles asked for (default 20 robot and legacy, 1 service)"
    )
    parser.add_argument(
        "--objects-per-scene",
        type=int,
        default=1,
        choices=range(1, MAX_OBJECTS_PER_SCENE + 1),
        metavar="N",
        help=f"1 (default): one object per episode; 2..{MAX_OBJECTS_PER_SCENE}: each episode is a table of N "
        "objects to clear (clients/baxter_sim/clutter.py; summary_clutter.json)",
    )
    parser.add_argument(
        "--floor",
        choices=FLOORS,
        default=PollPolicy.floor,
        help="what --min-probability is compared with: the grasp's probability (default) or the service's "
        "execution_probability where it gives one",
    )
    parser.add_argument("--separate-touching", action="store_true", help="ask the service to split objects that touch")
    parser.add_argument(
        "--gripper",
        default=None,
        help="the gripper sent with every request: a preset name (e.g. rethink_electric) or the service's JSON; "
        f"default what the simulated Baxter's fingers reach: '{SIM_GRIPPER_JOINT_RANGES}', or with --finger-ranges "
        f"robosuite '{SIM_GRIPPER}'",
    )
    parser.add_argument(
        "--finger-ranges",
        choices=FINGER_RANGES,
        default=DEFAULT_FINGER_RANGES,
        help="joints (default): each simulated finger's actuator ranged as its own joint (1.44-7.86 cm, Baxter's "
        "span); robosuite: as robosuite ranges them (each the other finger's range: 1.34-5.96 cm, the runs reported "
        "before reports/studies/baxter_span_paired/)",
    )
    parser.add_argument(
        "--avoid-failed",
        action="store_true",
        help="on a table of several objects, also send a disc around each of the table's failed grasps as avoid "
        "(the gripper's half opening wide), so that the service answers the other objects first "
        "(reports/studies/avoid_failed/)",
    )
    parser.add_argument(
        "--arm-tracking",
        choices=ARM_TRACKINGS,
        default=DEFAULT_ARM_TRACKING,
        help="osc (default): the simulated arms follow their targets by robosuite's controller alone, short of those "
        "across the table; corrected: an outer loop feeds the grip site's remaining error back into the command "
        "(reports/studies/arm_tracking/)",
    )
    parser.add_argument(
        "--exclude-failed",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="on a table of several objects, send the table's failed grasps as exclude with every later request "
        "(default; adopted in reports/studies/exclude_failed_span/, every clutter run before it was made without)",
    )
    args = parser.parse_args(argv)
    clutter = args.objects_per_scene > 1
    separate = args.separate_touching
    if clutter and args.selection not in (None, "service"):
        parser.error("a table of several objects executes the service's own pose: --selection service")
    args.selection = args.selection or "service"
    args.gripper = args.gripper or sim_gripper(args.finger_ranges)
    policy = PollPolicy(
        polls=args.polls, min_probability=args.min_probability, floor=args.floor, send_floor=args.send_floor
    )
    seeds = list(range(args.seed, args.seed + args.episodes))
    top_k = args.top_k or (ROBOT_TOP_K if args.selection in ("robot", "legacy") else 1)

    from clients.baxter_sim.clutter import ATTEMPTS_PER_OBJECT, run_tables, summarise_tables  # (it imports this module)
    from clients.baxter_sim.scene import BaxterScene  # robosuite: only in the sim's venv

    with spawned_service() if args.spawn_service else _given(args.service) as url:
        client = GraspClient(url, api_key=args.api_key, timeout=60.0, retry=RetryPolicy(attempts=3))
        scene = BaxterScene(
            seeds[0],
            objects_per_scene=args.objects_per_scene,
            finger_ranges=args.finger_ranges,
            arm_tracking=args.arm_tracking,
        )
        try:
            if clutter:
                tables = run_tables(
                    scene,
                    client,
                    seeds,
                    policy,
                    args.out,
                    top_k=top_k,
                    separate_touching=separate,
                    exclude_failed=args.exclude_failed,
                    avoid_failed=args.avoid_failed,
                    gripper=args.gripper,
                )
            else:
                episodes = run(
                    scene,
                    client,
                    seeds,
                    policy,
                    args.out,
                    selection=args.selection,
                    top_k=top_k,
                    separate_touching=separate,
                    gripper=args.gripper,
                )
        finally:
            scene.close()
            client.close()
        try:
            model = client_model(url, args.api_key)
        except GraspClientError:
            model = None
    context = {
        "service": url if not args.spawn_service else "spawned",
        "model": model,
        "gripper": args.gripper,
        "finger_ranges": args.finger_ranges,
        "arm_tracking": args.arm_tracking,
        "selection": args.selection,
        "top_k": top_k,
        "poll_policy": policy.__dict__,
        "separate_touching": separate,
        "exclude_failed": args.exclude_failed,
        "avoid_failed": args.avoid_failed,
    }
    if clutter:
        n = args.objects_per_scene
        summary = summarise_tables(
            tables, **context, objects_per_scene=n, max_objects=n, attempts_per_table=ATTEMPTS_PER_OBJECT * n
        )
        print(clutter_line(summary))
        _write(args.out, "summary_clutter.json", summary)
        return 0
    summary = summarise(episodes, **context)
    line = (
        f"{summary['successes']}/{summary['episodes']} lifted ({summary['success_rate']:.0%}, 95 % CI "
        f"{summary['success_rate_95ci_wilson'][0]:.0%}–{summary['success_rate_95ci_wilson'][1]:.0%}); failures "
        f"{summary['failures_by_cause']}; p50 grasp latency {summary['grasp_latency_ms_p50']} ms; "
        f"selection {args.selection} (top-{top_k}); RSS {summary['rss_mb']} MiB"
    )
    print(line)
    _write(args.out, "summary.json", summary)
    return 0


def clutter_line(summary: dict[str, Any]) -> str:
    """A run of tables in one line (:func:`clients.baxter_sim.clutter.summarise_tables`' figures)."""
    low, high = summary["success_per_attempt_95ci_wilson"]
    rate = summary["success_per_attempt"]
    return (
        f"{summary['successes']}/{summary['attempts']} attempts lifted an object "
        f"({'-' if rate is None else f'{rate:.0%}'}, 95 % CI {low:.0%}–{high:.0%}); "
        f"{summary['tables_cleared']}/{summary['tables']} tables cleared; "
        f"{summary['attempts_per_object_removed']} attempts per object removed; failures "
        f"{summary['failures_by_cause']}; p50 grasp latency {summary['grasp_latency_ms_p50']} ms"
    )


def _write(out: Path | None, name: str, summary: dict[str, Any]) -> None:
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / name).write_text(json.dumps(summary, indent=2, default=_json_default) + "\n")


def client_model(url: str, api_key: str | None) -> dict[str, Any]:
    """The service's version and the model it answers with (``name/version``), for the summary."""
    with GraspClient(url, api_key=api_key) as client:
        return {"service_version": client.health().get("version"), "serving": client.models().get("serving")}


@contextmanager
def _given(url: str) -> Iterator[str]:
    yield url


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON: {type(value).__name__}")


if __name__ == "__main__":
    raise SystemExit(main())
