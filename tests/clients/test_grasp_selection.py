"""The robot's own choice (:mod:`clients.grasp_selection`): the service's ranking, with what only a robot knows —
whether it can reach a grasp — on the synthetic frame of ``test_legacy_selection`` (a block under a camera)."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np

from clients.grasp_selection import REACH_BASE_M, choose, reachable
from tests.clients.test_legacy_selection import answer, frame, grasp

INSIDE = np.array([0.7, 0.0, 0.05])


def _answer(*grasps, position=INSIDE):
    result = answer(*grasps)
    result.pose_base = SimpleNamespace(position_m=position, closing_axis=np.array([0.0, 1.0, 0.0]), opening_m=0.05)
    return result


def test_the_reach_is_a_box_in_the_base_frame() -> None:
    assert reachable(INSIDE)
    (x_low, _), (_, y_high), _ = REACH_BASE_M
    assert not reachable(np.array([x_low - 0.01, 0.0, 0.05])) and not reachable(np.array([0.7, y_high + 0.01, 0.05]))


def test_the_services_best_is_taken_when_the_robot_reaches_it() -> None:
    chosen = choose(frame(), _answer(grasp(0.0, 0.0, 0.0), grasp(0.02, 0.0, math.pi / 2)))
    assert chosen.index == 0 and chosen.reason.startswith("robot: the service's best")
    np.testing.assert_array_equal(chosen.position_m, INSIDE)


def test_a_vetoed_or_unreachable_grasp_gives_way_to_the_next_one_ranked(monkeypatch) -> None:
    # The test frame's base is the camera's foot, so the reach box is moved onto it here.
    monkeypatch.setattr("clients.grasp_selection.REACH_BASE_M", ((-0.2, 0.2), (-0.2, 0.2), (-0.1, 0.3)))
    vetoed = dataclasses.replace(grasp(0.0, 0.0, 0.0), checks={"vetoed": "a finger meets the scene"})
    chosen = choose(frame(), _answer(vetoed, grasp(0.0, 0.01, 0.0)))
    assert chosen.index == 1 and chosen.reason == "robot: the service's rank 1"
    # The service's best out of reach (its pose 2 m away): the next one, posed from the robot's own frame.
    far = _answer(grasp(0.0, 0.0, 0.0), grasp(0.0, 0.01, 0.0), position=np.array([2.0, 0.0, 0.05]))
    chosen = choose(frame(), far)
    assert chosen.index == 1 and abs(chosen.position_m[1] - 0.01) < 0.003


def test_with_nothing_reachable_the_services_best_comes_back_as_it_was() -> None:
    far = _answer(grasp(0.0, 0.0, 0.0), position=np.array([2.0, 0.0, 0.05]))
    chosen = choose(frame(), far)
    assert chosen.reason.startswith("fallback") and chosen.position_m[0] == 2.0
