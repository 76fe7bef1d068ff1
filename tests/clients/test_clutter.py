"""Clearing a cluttered table (:mod:`clients.baxter_sim.clutter`) without a simulator: a fake table whose every
execution ends as planned, and the service behind ``httpx.MockTransport``; the run's summary; the CLI's flag. What
the simulator itself does with several objects is in ``test_clutter_sim.py`` (sim venv)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pytest

from clients.baxter_sim.clutter import TILE_HEIGHT, TILE_WIDTH, Attempt, Table, clear_table, summarise_tables
from clients.robot_client import PollPolicy, main
from tests.clients.test_robot_client import NO_OBJECT, POSE, answer, service


@dataclass(frozen=True)
class Spec:
    kind: str

    def to_json(self) -> dict:
        return {"kind": self.kind, "size": None, "rgba": None}


@dataclass(frozen=True)
class Step:
    """What one execution does: its cause, the objects it lifted, the object judged, and those it pushed off."""

    cause: str
    lifted: tuple[int, ...] = ()
    judged: int | None = None
    fell: tuple[int, ...] = ()


@dataclass
class Outcome:
    cause: str
    lifted: tuple[int, ...]
    judged: int | None

    def to_json(self) -> dict:
        return {"cause": self.cause, "lifted": list(self.lifted), "judged": self.judged, "detail": "fake"}


@dataclass
class FakeTable:
    """A table of ``kinds`` whose k-th execution ends as ``plan[k]``; it records what it was asked."""

    kinds: tuple[str, ...]
    plan: list[Step]
    executed: list = field(default_factory=list)
    asides: list[list[int]] = field(default_factory=list)
    parks: int = 0
    fallen: list[int] = field(default_factory=list)

    @property
    def object_specs(self) -> tuple[Spec, ...]:
        return tuple(Spec(kind) for kind in self.kinds)

    def reset(self, seed: int) -> Spec:
        self.executed, self.asides, self.parks, self.fallen = [], [], 0, []
        return self.object_specs[0]

    def capture(self):
        rgb = np.zeros((48, 64, 3), np.uint8)
        return rgb, np.full((48, 64), 0.8, np.float32), (60.0, 60.0, 31.5, 23.5), np.eye(4)

    def execute(self, pose_base, opening_m: float) -> Outcome:
        step = self.plan[len(self.executed)]
        self.executed.append(pose_base.position_m.tolist())
        self.fallen += step.fell
        return Outcome(step.cause, step.lifted, step.judged)

    def put_aside(self, indices: list[int]) -> None:
        self.asides.append(list(indices))

    def park(self) -> None:
        self.parks += 1

    def on_table(self) -> list[int]:
        gone = {k for aside in self.asides for k in aside} | set(self.fallen)
        return [k for k in range(len(self.kinds)) if k not in gone]

    def neighbour_gaps_m(self) -> list[float]:
        return [0.002] * len(self.kinds)


def success(k: int) -> Step:
    return Step("success", (k,), k)


def failure(cause: str, k: int = 0, fell: tuple[int, ...] = ()) -> Step:
    return Step(cause, (), k, fell)


@pytest.mark.parametrize(
    ("kinds", "plan", "causes", "removed", "fell", "cleared"),
    [
        (("can", "box"), [success(1), success(0)], ["success", "success"], [1, 0], [], True),
        (("can", "box", "milk"), [failure("slip", 2), success(2), success(0), success(1)], None, [2, 0, 1], [], True),
        # The budget: 2 attempts per object, then the table is left as it is.
        (("can", "box"), [failure("miss")] * 4, ["miss"] * 4, [], [], False),
        # An object pushed off the table is gone, not removed: the table empties without being cleared.
        (("can", "box"), [failure("collision", 0, fell=(1,)), success(0)], ["collision", "success"], [0], [1], False),
        # Two objects lifted together are both put aside.
        (("can", "box", "milk"), [Step("success", (0, 2), 0), success(1)], ["success", "success"], [0, 2, 1], [], True),
    ],
)
def test_a_table_is_tried_until_empty_or_out_of_attempts(kinds, plan, causes, removed, fell, cleared) -> None:
    client, seen = service([(200, answer())])
    scene = FakeTable(kinds, plan)
    table = clear_table(scene, client, 1000, PollPolicy(polls=1), sleep=lambda _: None)
    assert [a.cause for a in table.attempts] == (causes or [s.cause for s in plan])
    assert (table.removed, table.fell, table.cleared) == (removed, fell, cleared)
    assert table.left == [k for k in range(len(kinds)) if k not in removed and k not in fell]
    assert len(table.attempts) <= 2 * len(kinds)
    # Every executed attempt parks the arms after it; only what was lifted is put aside.
    assert scene.parks == len(table.attempts)
    assert scene.asides == [list(s.lifted) for s in plan[: len(table.attempts)] if s.cause == "success"]
    assert all(f'name="max_objects"\r\n\r\n{len(kinds)}'.encode() in r.content for r in seen)
    assert scene.executed[0] == POSE["position_m"]  # the service's own best pose, as it came
    assert table.attempts[0].on_table == len(kinds)


def test_no_detection_uses_an_attempt_and_moves_nothing() -> None:
    client, seen = service([NO_OBJECT, (200, answer())])
    scene = FakeTable(("can", "box"), [success(0), success(1)])
    table = clear_table(scene, client, 1000, PollPolicy(polls=1), sleep=lambda _: None)
    assert [a.cause for a in table.attempts] == ["no_detection", "success", "success"]
    first = table.attempts[0]
    assert (first.object, first.kind, first.polls, first.waits) == (None, None, 1, ["no object found"])
    assert scene.parks == 2  # no arm moved for the attempt without an answer
    assert table.cleared and len(seen) == 3


def test_the_record_names_the_object_and_its_kind() -> None:
    client, _ = service([(200, answer(0.7))])
    table = clear_table(
        FakeTable(("can", "box"), [failure("slip", 1), success(1), success(0)]),
        client,
        1042,
        PollPolicy(polls=1),
        sleep=lambda _: None,
    )
    record = json.loads(json.dumps(table.to_json()))
    assert record["seed"] == 1042 and record["kinds"] == ["can", "box"] and record["cleared"]
    assert [(a["object"], a["kind"], a["removed"]) for a in record["attempts"]] == [
        (1, "box", []),
        (1, "box", [1]),
        (0, "can", [0]),
    ]
    assert record["attempts"][0]["probability"] == 0.7
    assert record["gaps_m"] == [0.002, 0.002]


def test_one_png_per_table(tmp_path: Path) -> None:
    client, _ = service([(200, answer())])
    scene = FakeTable(("can", "box"), [failure("miss"), success(0), success(1)])
    clear_table(scene, client, 1003, PollPolicy(polls=1), sleep=lambda _: None, out=tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["table_1003.png"]
    mosaic = cv2.imread(str(tmp_path / "table_1003.png"))
    assert mosaic.shape == (TILE_HEIGHT, 4 * TILE_WIDTH, 3)  # three attempts and the table after them


def table(seed: int, kinds: list[str], attempts: list[tuple[str, int | None, list[int]]], fell=()) -> Table:
    """A finished table's record: each attempt (cause, object, removed) answered in 40 + seed ms, unless it had no
    answer (no object)."""
    records = [
        Attempt(k + 1, 0, cause, obj, None, removed)
        if obj is None
        else Attempt(k + 1, 0, cause, obj, kinds[obj], removed, latency_ms=40.0 + seed)
        for k, (cause, obj, removed) in enumerate(attempts)
    ]
    removed = [k for a in records for k in a.removed]
    left = [k for k in range(len(kinds)) if k not in removed and k not in fell]
    objects = [{"kind": kind} for kind in kinds]
    return Table(seed, objects, [0.003, 0.01], records, removed, left, list(fell), table_s=5.0)


def test_summary_of_tables() -> None:
    tables = [
        table(0, ["can", "box"], [("success", 0, [0]), ("success", 1, [1])]),
        table(10, ["can", "milk"], [("slip", 1, []), ("success", 1, [1]), ("miss", 0, []), ("collision", 0, [])]),
        table(20, ["box", "box"], [("no_detection", None, []), ("success", 0, [0])], fell=(1,)),
    ]
    summary = summarise_tables(tables, objects_per_scene=2)
    assert summary["objects_per_scene"] == 2
    assert (summary["tables"], summary["attempts"], summary["successes"]) == (3, 8, 4)
    assert summary["success_per_attempt"] == 0.5
    assert summary["success_per_attempt_95ci_wilson"] == [0.2152, 0.7848]
    assert (summary["tables_cleared"], summary["tables_cleared_share"]) == (1, 1 / 3)
    assert (summary["objects"], summary["objects_removed"], summary["objects_fell_off"]) == (6, 4, 1)
    assert summary["objects_left"] == 1
    assert summary["attempts_per_object_removed"] == 2.0
    assert summary["attempts_per_table_mean"] == 8 / 3
    assert summary["failures_by_cause"] == {"slip": 1, "miss": 1, "collision": 1, "no_detection": 1}
    assert summary["by_kind"] == {
        "box": {"objects": 3, "removed": 2, "attempts": 2, "successes": 2},
        "can": {"objects": 2, "removed": 1, "attempts": 3, "successes": 1},
        "milk": {"objects": 1, "removed": 1, "attempts": 2, "successes": 1},
    }
    assert summary["grasp_latency_ms_p50"] == 50.0
    assert summary["tables_with_touching_pair"] == 3
    assert [t["seed"] for t in summary["per_table"]] == [0, 10, 20]
    assert json.loads(json.dumps(summary))["per_table"][2]["fell"] == [1]


def test_summary_of_nothing() -> None:
    summary = summarise_tables([])
    assert summary["success_per_attempt"] is None and summary["attempts_per_object_removed"] is None
    assert summary["success_per_attempt_95ci_wilson"] == [0.0, 1.0]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--objects-per-scene", "3", "--selection", "robot"], "--selection service"),
        (["--objects-per-scene", "5"], "invalid choice: 5"),
        (["--objects-per-scene", "0"], "invalid choice: 0"),
    ],
)
def test_the_flag_refuses_what_a_table_cannot_take(argv, message, capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def _excluded(request, name: str = "exclude") -> list | None:
    """The ``exclude`` form field (or the field ``name``) a request sent (JSON), or ``None`` when it sent none."""
    marker = f'name="{name}"\r\n\r\n'.encode()
    if marker not in request.content:
        return None
    return json.loads(request.content.split(marker, 1)[1].split(b"\r\n", 1)[0])


def test_with_send_floor_every_request_carries_the_probability_floor_and_without_it_none_does() -> None:
    """``PollPolicy.send_floor``: the loop's probability floor goes with each request as ``min_probability`` (the
    service then answers its best grasp at or above it); not with the execution floor, nor by default."""
    for policy, expected in (
        (PollPolicy(polls=1, send_floor=True), 0.05),
        (PollPolicy(polls=1, send_floor=True, floor="execution"), None),
        (PollPolicy(polls=1), None),
    ):
        client, seen = service([(200, answer(0.6)), (200, answer(0.7))])
        scene = FakeTable(("can", "box"), [success(0), success(1)])
        clear_table(scene, client, 1000, policy, sleep=lambda _: None)
        assert [_excluded(r, "min_probability") for r in seen] == [expected, expected]
        assert policy.floor_sent == expected


def test_each_failed_attempt_is_excluded_from_the_later_requests_of_its_table() -> None:
    first, second = answer(0.6), answer(0.5)
    second["best"] = {**second["best"], "x": 100.0, "y": 50.0, "angle_rad": 0.5}
    client, seen = service([(200, first), (200, second), (200, answer(0.7)), (200, answer(0.7))])
    scene = FakeTable(("can", "box"), [failure("slip", 0), failure("miss", 0), success(0), success(1)])
    table = clear_table(scene, client, 1000, PollPolicy(polls=1), sleep=lambda _: None, exclude_failed=True)
    sent = [_excluded(r) for r in seen]
    # The first request excludes nothing; each later one every failure of the table so far, as the service
    # answered it (x, y, angle_rad, opening_px, jaw_px); a success adds nothing.
    assert sent[0] is None
    assert sent[1] == [[320.0, 240.0, 0.0, 40.0, 10.0]]
    assert sent[2] == sent[3] == [[320.0, 240.0, 0.0, 40.0, 10.0], [100.0, 50.0, 0.5, 40.0, 10.0]]
    assert [a.excluded for a in table.attempts] == [0, 1, 2, 2]
    assert table.cleared


def test_a_new_table_starts_with_nothing_excluded_and_without_the_option_nothing_is() -> None:
    client, seen = service([(200, answer())])
    scene = FakeTable(("can", "box"), [failure("miss", 0), success(0), success(1)])
    clear_table(scene, client, 1000, PollPolicy(polls=1), sleep=lambda _: None, exclude_failed=True)
    assert _excluded(seen[1]) is not None
    scene.plan = [success(0), success(1)]
    before = len(seen)
    clear_table(scene, client, 1001, PollPolicy(polls=1), sleep=lambda _: None, exclude_failed=True)
    assert _excluded(seen[before]) is None
    # Without exclude_failed (on by default: reports/studies/exclude_failed_span/) no request excludes anything.
    client, seen = service([(200, answer())])
    table = clear_table(FakeTable(("can", "box"), [failure("miss", 0), success(0), success(1)]), client, 1000,
                        PollPolicy(polls=1), sleep=lambda _: None, exclude_failed=False)  # fmt: skip
    assert [_excluded(r) for r in seen] == [None, None, None] and [a.excluded for a in table.attempts] == [0, 0, 0]


def _avoided(request) -> list | None:
    """The ``avoid`` form field a request sent (JSON), or ``None`` when it sent none."""
    return _excluded(request, "avoid")


def test_with_avoid_failed_each_failure_adds_a_disc_of_the_grippers_half_opening_to_the_later_requests() -> None:
    """``avoid_failed``: after each failed attempt the later requests of the table send a disc around the failed
    grasp's centre, the gripper's half opening (``--gripper``'s JSON) at the depth there in pixels through fx: the
    fake frame's 0.8 m and fx 60; the attempt records how many it sent and what the answer says they did."""
    avoided = {**answer(0.7), "avoid": "applied"}
    client, seen = service([(200, answer(0.6)), (200, avoided), (200, avoided)])
    scene = FakeTable(("can", "box"), [failure("slip", 0), success(1), success(0)])
    gripper = json.dumps({"max_opening_m": 0.08, "plate_width_m": 0.008})
    table = clear_table(scene, client, 1000, PollPolicy(polls=1), sleep=lambda _: None, gripper=gripper,
                        avoid_failed=True)  # fmt: skip
    sent = [_avoided(r) for r in seen]
    assert sent[0] is None
    assert sent[1] == sent[2] == [[320.0, 240.0, pytest.approx(60 * 0.04 / 0.8)]]
    assert [a.avoided for a in table.attempts] == [0, 1, 1]
    assert [a.avoid for a in table.attempts] == [None, "applied", "applied"]
    assert table.cleared
    # Without it (the default) no request sends a disc.
    client, seen = service([(200, answer())])
    clear_table(FakeTable(("can", "box"), [failure("miss", 0), success(0), success(1)]), client, 1000,
                PollPolicy(polls=1), sleep=lambda _: None)  # fmt: skip
    assert [_avoided(r) for r in seen] == [None, None, None]


def test_a_table_asks_the_service_to_separate_touching_objects_only_when_told_to() -> None:
    field = b'name="separate_touching"\r\n\r\ntrue'
    client, seen = service([(200, answer())])
    table = FakeTable(("can", "box"), [success(0), success(1)])
    clear_table(table, client, 1000, PollPolicy(polls=1), sleep=lambda _: None, separate_touching=True)
    assert seen and all(field in r.content for r in seen)
    client, seen = service([(200, answer())])
    clear_table(
        FakeTable(("can", "box"), [success(0), success(1)]), client, 1000, PollPolicy(polls=1), sleep=lambda _: None
    )
    assert seen and not any(b'name="separate_touching"' in r.content for r in seen)


def test_each_attempt_records_whether_the_service_split_touching_objects_and_the_run_counts_them() -> None:
    split = {**answer(), "touching_split": "fallback"}
    client, _ = service([(200, split), (200, split), (200, answer())])
    table = clear_table(FakeTable(("can", "box", "milk"), [failure("slip", 0), success(0), success(1), success(2)]),
                        client, 1000, PollPolicy(polls=1), sleep=lambda _: None)  # fmt: skip
    assert [a.touching_split for a in table.attempts] == ["fallback", "fallback", None, None]
    summary = summarise_tables([table])
    assert summary["split_fallback_attempts"] == 2 and summary["split_fallback_successes"] == 1
    assert summary["touching_split_attempts"] == {"fallback": 2}  # (the fake's plain answers give none)


def test_the_summary_gives_the_success_per_attempt_and_per_attempt_that_executed_a_grasp() -> None:
    client, _ = service([(200, answer())])
    table = clear_table(FakeTable(("can", "box"), [failure("slip", 0), success(0)]), client, 1000,
                        PollPolicy(polls=1), sleep=lambda _: None, max_attempts=2)  # fmt: skip
    client, _ = service([NO_OBJECT])
    empty = clear_table(FakeTable(("can",), []), client, 1001, PollPolicy(polls=1), sleep=lambda _: None)
    summary = summarise_tables([table, empty])
    assert [a.cause for a in empty.attempts] == ["no_detection", "no_detection"]
    assert (summary["attempts"], summary["successes"], summary["executed_attempts"]) == (4, 1, 2)
    assert summary["success_per_attempt"] == 0.25 and summary["success_per_executed_attempt"] == 0.5


def test_before_grasp_sees_each_attempts_answer_before_anything_is_executed() -> None:
    """``clear_table(before_grasp=…)`` (``studies/paired_states.py``): called once per attempt, with its number, the
    capture answered and the answer (``None`` without a usable one), while the arm has not moved for it."""
    client, _ = service([NO_OBJECT, (200, answer(0.6)), (200, answer(0.7)), (200, answer(0.8))])
    scene = FakeTable(("can", "box"), [failure("slip", 0), success(0), success(1)])
    seen: list[tuple[int, bool, int, int]] = []

    def before_grasp(number: int, capture, result, excluded) -> None:
        assert capture[0].shape == (48, 64, 3)
        seen.append((number, result is None, len(scene.executed), scene.parks, len(excluded)))

    table = clear_table(scene, client, 1000, PollPolicy(polls=1), sleep=lambda _: None, before_grasp=before_grasp)
    assert [a.cause for a in table.attempts] == ["no_detection", "slip", "success", "success"]
    # By default the table's failed grasps are excluded: the slip (attempt 2) is, from attempt 3 on.
    assert seen == [(1, True, 0, 0, 0), (2, False, 0, 0, 0), (3, False, 1, 1, 1), (4, False, 2, 2, 1)]
