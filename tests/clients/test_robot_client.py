"""The robot client's polling loop, without a simulator: a fake scene and the service behind ``httpx.MockTransport``
(503 then an answer, no object, a low probability, a rejected request, a down service)."""

from __future__ import annotations

import contextlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import numpy as np
import pytest

from clients.grasp_client import GraspClient, GraspResult, RetryPolicy
from clients.robot_client import Episode, PollPolicy, run_episode, summarise, wilson_interval

POSE = {
    "frame_id": "base",
    "position_m": [0.6, -0.05, -0.07],
    "quaternion_xyzw": [1.0, 0.0, 0.0, 0.0],
    "roll_pitch_yaw_rad": [3.14159, 0.0, 0.0],
    "approach": [0.0, 0.0, -1.0],
    "closing_axis": [0.0, 1.0, 0.0],
    "opening_m": 0.05,
    "jaw_m": 0.011,
}


def answer(probability: float = 0.6, pose: bool = True) -> dict:
    grasp = {
        "x": 320.0,
        "y": 240.0,
        "angle_rad": 0.0,
        "opening_px": 40.0,
        "jaw_px": 10.0,
        "corners": [[300, 235], [340, 235], [340, 245], [300, 245]],
        "probability": probability,
    }
    return {
        "best": grasp,
        "grasps": [grasp],
        "pose": {**POSE, "frame_id": "camera_optical"} if pose else None,
        "pose_base": POSE if pose else None,
        "pose_unavailable_reason": None if pose else "no depth",
        "model": "grasp-forest",
        "model_version": "v0003",
    }


def vetoed(body: dict, reason: str = "fingers: no room") -> dict:
    """``body`` with its best grasp vetoed, as the service answers when it vetoed every candidate."""
    best = {**body["best"], "checks": {"vetoed": reason, "skipped": {}}}
    return {**body, "best": best, "grasps": [best]}


@dataclass
class Outcome:
    cause: str

    def to_json(self) -> dict:
        return {"cause": self.cause, "detail": "fake"}


@dataclass
class FakeScene:
    """A scene whose frames are blank and whose every execution ends in ``cause``; it records what it was asked."""

    cause: str = "success"
    executed: list = field(default_factory=list)
    captures: int = 0

    def reset(self, seed: int):
        return type("Spec", (), {"kind": "box"})()

    def capture(self):
        self.captures += 1
        rgb = np.zeros((48, 64, 3), np.uint8)
        return rgb, np.full((48, 64), 0.8, np.float32), (60.0, 60.0, 31.5, 23.5), np.eye(4)

    def execute(self, pose_base, opening_m: float):
        self.executed.append((pose_base.position_m.tolist(), opening_m))
        return Outcome(self.cause)

    def render(self):
        return np.zeros((48, 64, 3), np.uint8)


def service(responses: list) -> tuple[GraspClient, list[httpx.Request]]:
    """A client whose service answers ``responses`` in turn (a status and a body, or an exception to raise)."""
    seen: list[httpx.Request] = []

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(request)
        item = responses[min(len(seen), len(responses)) - 1]
        if isinstance(item, Exception):
            raise item
        status, body = item
        return httpx.Response(status, json=body)

    http = httpx.Client(transport=httpx.MockTransport(handler))
    client = GraspClient("http://grasp.test", http=http, retry=RetryPolicy(attempts=1), sleep=lambda _: None)
    return client, seen


NO_OBJECT = (422, {"detail": "no object", "code": "no_object_found"})
BUSY = (503, {"detail": "busy", "code": "overloaded"})
DOWN = httpx.ConnectError("refused")


@pytest.mark.parametrize(
    ("responses", "cause", "polls", "waits"),
    [
        ([(200, answer())], "success", 1, []),
        ([BUSY, (200, answer())], "success", 2, ["service unavailable"]),
        ([DOWN, DOWN, (200, answer())], "success", 3, ["service unavailable", "service unavailable"]),
        ([NO_OBJECT, (200, answer())], "success", 2, ["no object found"]),
        ([(200, answer(0.01)), (200, answer(0.5))], "success", 2, ["probability 0.010 < 0.05"]),
        ([(200, answer(pose=False)), (200, answer())], "success", 2, ["no pose (no depth)"]),
        ([(200, vetoed(answer()))] * 4, "no_detection", 4, ["every candidate vetoed (fingers: no room)"] * 4),
        ([(200, vetoed(answer())), (200, answer())], "success", 2, ["every candidate vetoed"]),
        ([(500, {"detail": "boom", "code": "internal_error"}), (200, answer())], "success", 2, ["service error"]),
        ([(200, {"not": "an answer"}), (200, answer())], "success", 2, ["service error"]),
        ([NO_OBJECT] * 4, "no_detection", 4, ["no object found"] * 4),
        ([DOWN] * 4, "no_detection", 4, ["service unavailable"] * 4),
        ([(400, {"detail": "bad field", "code": "invalid_field"})], "no_detection", 1, ["request rejected"]),
    ],
)
def test_polls_until_a_usable_grasp(responses, cause, polls, waits) -> None:
    client, seen = service(responses)
    slept: list[float] = []
    scene = FakeScene()
    episode = run_episode(scene, client, 7, PollPolicy(polls=4, base_s=1.0, cap_s=3.0), sleep=slept.append)
    assert (episode.cause, episode.polls, len(seen)) == (cause, polls, polls)
    assert len(episode.waits) == len(waits)
    assert all(wait.startswith(prefix) for wait, prefix in zip(episode.waits, waits, strict=True)), episode.waits
    # Bounded backoff: 1, 2, then capped at 3 s; no wait after the last poll, an answer or a rejection.
    assert slept == [1.0, 2.0, 3.0][: polls - 1]
    assert len(scene.executed) == (cause == "success")


def test_an_episode_records_whether_the_service_split_touching_objects() -> None:
    client, _ = service([(200, {**answer(), "touching_split": "fallback"})])
    assert run_episode(FakeScene(), client, 0, PollPolicy(), sleep=lambda _: None).touching_split == "fallback"
    client, _ = service([(200, answer())])  # a service from before the field
    assert run_episode(FakeScene(), client, 0, PollPolicy(), sleep=lambda _: None).touching_split is None


def test_the_request_carries_intrinsics_camera_to_base_and_the_baxter_gripper() -> None:
    """The simulated Baxter's gripper as its fingers really move under the scene's default ranges (Baxter's own
    span), in metres, and the service's reader takes it."""
    from app.core.gripper import parse_gripper
    from clients.robot_client import SIM_GRIPPER_JOINT_RANGES

    client, seen = service([(200, answer())])
    run_episode(FakeScene(), client, 0, PollPolicy(), sleep=lambda _: None)
    body = seen[0].content
    assert f'name="gripper"\r\n\r\n{SIM_GRIPPER_JOINT_RANGES}'.encode() in body
    gripper = parse_gripper(SIM_GRIPPER_JOINT_RANGES)
    assert gripper is not None and (gripper.min_opening_m, gripper.max_opening_m) == (0.0144, 0.0786)
    assert b'name="intrinsics"\r\n\r\n60.0,60.0,31.5,23.5' in body
    assert b'name="camera_to_base"\r\n\r\n1.0,0.0,0.0,0.0,0.0,1.0' in body
    assert b'name="depth_kind"\r\n\r\nz' in body


def test_the_sim_gripper_follows_the_finger_ranges() -> None:
    """``--finger-ranges`` sends the span the fingers then reach (the sim's self-check measures both); the default
    is the scene's default ranges', Baxter's own."""
    from app.core.gripper import parse_gripper
    from clients.baxter_sim.scene import DEFAULT_FINGER_RANGES
    from clients.robot_client import GRIPPER, SIM_GRIPPER, sim_gripper

    assert DEFAULT_FINGER_RANGES == "joints" and sim_gripper("joints") == GRIPPER
    joints = parse_gripper(sim_gripper("joints"))
    assert joints is not None and (joints.min_opening_m, joints.max_opening_m) == (0.0144, 0.0786)
    assert sim_gripper("robosuite") == SIM_GRIPPER
    with pytest.raises(ValueError, match="finger_ranges"):
        sim_gripper("swapped")


def test_the_scenes_pad_spans_are_the_grippers_the_client_sends() -> None:
    """``PAD_SPAN_M`` (what ``BaxterScene.preshape`` maps a width by) is the span of the gripper JSON the client
    sends under each finger ranging (the self-check measures the latter)."""
    from app.core.gripper import parse_gripper
    from clients.baxter_sim.scene import FINGER_RANGES, PAD_SPAN_M
    from clients.robot_client import sim_gripper

    for ranges in FINGER_RANGES:
        gripper = parse_gripper(sim_gripper(ranges))
        assert gripper is not None and PAD_SPAN_M[ranges] == (gripper.min_opening_m, gripper.max_opening_m)


def test_the_fingers_preshape_to_the_answers_width_and_a_clearance() -> None:
    """``preshape_width_m``: the answer's ``checks.width_m`` and the clearance on each side, at most the widest
    opening; fully open (``None``) without a width or without a clearance."""
    from clients.grasp_results import GraspResult
    from clients.robot_client import preshape_width_m

    def result(checks: dict | None) -> GraspResult:
        body = answer()
        body["best"] = {**body["best"], "checks": checks}
        return GraspResult.from_json(body, latency_ms=1.0, request_id=None)

    assert preshape_width_m(result({"width_m": 0.04}), 0.01, 0.0786) == pytest.approx(0.06)
    assert preshape_width_m(result({"width_m": 0.07}), 0.01, 0.0786) == pytest.approx(0.0786)
    assert preshape_width_m(result({"width_m": 0.04}), 0.0, 0.0786) is None
    assert preshape_width_m(result({"width_m": None}), 0.01, 0.0786) is None
    assert preshape_width_m(result(None), 0.01, 0.0786) is None


def test_another_gripper_is_sent_as_given() -> None:
    """``--gripper rethink_electric``: a preset name reaches the service as it is."""
    client, seen = service([(200, answer())])
    run_episode(FakeScene(), client, 0, PollPolicy(), sleep=lambda _: None, gripper="rethink_electric")
    assert b'name="gripper"\r\n\r\nrethink_electric' in seen[0].content


def test_writes_the_episode_frames(tmp_path: Path) -> None:
    client, _ = service([(200, answer())])
    episode = run_episode(FakeScene(), client, 3, PollPolicy(), sleep=lambda _: None, out=tmp_path)
    assert episode.cause == "success"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episode_0003_grasp.png", "episode_0003_lift.png"]


def test_the_legacy_selection_asks_for_the_top_k_and_falls_back_to_the_service_pose_on_a_bare_table() -> None:
    client, seen = service([(200, answer())])
    scene = FakeScene()
    episode = run_episode(scene, client, 0, PollPolicy(), sleep=lambda _: None, selection="legacy", top_k=20)
    assert b'name="top_k"\r\n\r\n20' in seen[0].content
    # The fake frame is a bare table (flat depth): nothing stands on it, so the robot takes the service's pose.
    assert episode.selection == "legacy" and episode.chosen.startswith("fallback")
    assert scene.executed == [(POSE["position_m"], POSE["opening_m"])]


def test_an_unknown_selection_is_refused() -> None:
    client, _ = service([(200, answer())])
    with pytest.raises(ValueError, match="selection"):
        run_episode(FakeScene(), client, 0, PollPolicy(), selection="oracle")


@pytest.mark.parametrize(
    ("successes", "n", "expected", "context"),
    [
        (27, 30, (0.744, 0.965), contextlib.nullcontext()),
        (30, 30, (0.886, 1.0), contextlib.nullcontext()),
        (0, 30, (0.0, 0.114), contextlib.nullcontext()),
        (0, 0, (0.0, 1.0), contextlib.nullcontext()),
    ],
)
def test_wilson_interval(successes, n, expected, context) -> None:
    with context:
        low, high = wilson_interval(successes, n)
    assert (round(low, 3), round(high, 3)) == expected


def test_summary_counts_failures_by_cause_and_kind() -> None:
    episodes = [
        Episode(seed=0, kind="can", cause="success", latency_ms=40.0),
        Episode(seed=1, kind="can", cause="slip", latency_ms=60.0, touching_split="fallback"),
        Episode(seed=2, kind="box", cause="no_detection"),
    ]
    summary = summarise(episodes)
    assert summary["failures_by_cause"] == {"slip": 1, "no_detection": 1}
    assert summary["split_fallback_episodes"] == 1
    assert summary["by_kind"] == {"box": {"episodes": 1, "successes": 0}, "can": {"episodes": 2, "successes": 1}}
    assert summary["grasp_latency_ms_p50"] == 50.0
    assert summary["rss_mb"] is None  # no episode measured it
    assert json.loads(json.dumps(summary))["successes"] == 1


def test_poll_policy_refuses_nonsense() -> None:
    with pytest.raises(ValueError, match="polls"):
        PollPolicy(polls=0)


def _with_execution(probability: float, execution_probability: float) -> dict:
    body = answer(probability)
    body["best"] = {**body["best"], "execution_probability": execution_probability}
    return body


@pytest.mark.parametrize(
    ("probability", "execution_probability", "polls", "waits"),
    [
        # The service's estimate that this gripper lifts the object decides, where it gives one ...
        (0.01, 0.6, 1, []),
        (0.6, 0.01, 2, ["probability 0.010 < 0.05"]),
    ],
)
def test_the_probability_floor_may_read_the_execution_probability(
    probability, execution_probability, polls, waits
) -> None:
    client, _ = service([(200, _with_execution(probability, execution_probability)), (200, answer(0.5))])
    episode = run_episode(FakeScene(), client, 7, PollPolicy(polls=4, floor="execution"), sleep=lambda _: None)
    assert (episode.cause, episode.polls, episode.waits) == ("success", polls, waits)
    # By default (it did not clear its study's bar) the floor reads the probability alone.
    client, _ = service([(200, _with_execution(probability, execution_probability)), (200, answer(0.5))])
    episode = run_episode(FakeScene(), client, 7, PollPolicy(polls=4), sleep=lambda _: None)
    assert episode.polls == (1 if probability >= 0.05 else 2)
    with pytest.raises(ValueError, match="floor"):
        PollPolicy(floor="forest")


def test_a_grasp_without_an_execution_probability_is_judged_by_its_probability() -> None:
    # ... and its probability, where it does not (the first row of test_polls_until_a_usable_grasp's 0.010 too).
    body = answer(0.3)
    grasp = GraspResult.from_json(body, 1.0, None).best
    assert (grasp.execution_probability, grasp.success_probability) == (None, 0.3)
    body["best"]["execution_probability"] = 0.8
    assert GraspResult.from_json(body, 1.0, None).best.success_probability == 0.8


def test_a_grasp_carries_the_answer_rerankers_probability_where_the_service_gives_one() -> None:
    body = answer(0.3)
    assert GraspResult.from_json(body, 1.0, None).best.answer_probability is None
    body["best"]["answer_probability"] = 0.7
    grasp = GraspResult.from_json(body, 1.0, None).best
    assert grasp.answer_probability == 0.7 and grasp.success_probability == 0.3  # the floor reads what it read


def test_a_lone_object_is_not_separated_unless_asked() -> None:
    client, seen = service([(200, answer())])
    run_episode(FakeScene(), client, 7, PollPolicy(polls=1), sleep=lambda _: None)
    assert b'name="separate_touching"' not in seen[0].content
    client, seen = service([(200, answer())])
    run_episode(FakeScene(), client, 7, PollPolicy(polls=1), sleep=lambda _: None, separate_touching=True)
    assert b'name="separate_touching"\r\n\r\ntrue' in seen[0].content


def test_the_simulated_grippers_hand_is_the_same_gripper_with_its_hands_sizes() -> None:
    """``SIM_GRIPPER_WITH_HAND`` (``studies/paired_states.py --b-gripper``): the fingers as ``SIM_GRIPPER`` gives
    them, and the hand robosuite's gripper base has (``rethink_gripper.xml``)."""
    from app.core.gripper import parse_gripper
    from clients.robot_client import SIM_GRIPPER, SIM_GRIPPER_WITH_HAND

    plain, handed = parse_gripper(SIM_GRIPPER), parse_gripper(SIM_GRIPPER_WITH_HAND)
    assert plain is not None and handed is not None and handed.has_hand and not plain.has_hand
    assert (handed.max_opening_m, handed.min_opening_m, handed.plate_width_m) == (0.0596, 0.0134, 0.008)
    assert (handed.hand_length_m, handed.hand_width_m, handed.hand_above_tips_m) == (0.104, 0.066, 0.054)
