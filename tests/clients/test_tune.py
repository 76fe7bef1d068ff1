"""The tuning runner's guards (:mod:`clients.baxter_sim.tune`): tuning seeds only, known constants only."""

from __future__ import annotations

import pytest

from clients import legacy_selection as grasp_selection
from clients.baxter_sim.tune import apply_setting, main, parse_seeds


def test_parses_lists_and_ranges_of_tuning_seeds() -> None:
    assert parse_seeds("1001, 1017,1040-1043") == [1001, 1017, 1040, 1041, 1042, 1043]


@pytest.mark.parametrize("text", ["0-29", "1199-1200", "5000", "999"])
def test_refuses_seeds_outside_the_tuning_range(text: str) -> None:
    with pytest.raises(ValueError, match="tuning seeds must lie in 1000–1199"):
        parse_seeds(text)


def test_sets_a_constant_of_a_tunable_module(monkeypatch) -> None:
    monkeypatch.setattr(grasp_selection, "WIDTH_WEIGHT", grasp_selection.WIDTH_WEIGHT)
    assert apply_setting("clients.legacy_selection.WIDTH_WEIGHT=0.25") == (
        "clients.legacy_selection.WIDTH_WEIGHT",
        0.25,
    )
    assert grasp_selection.WIDTH_WEIGHT == 0.25


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("app.config.ANYTHING=1", "MODULE one of"),
        ("clients.legacy_selection.choose_by_centring=1", "MODULE one of"),
        ("clients.legacy_selection.NO_SUCH_CONSTANT=1", "has no constant"),
        ("clients.baxter_sim.grasping.CAUSES=1", "not a number"),
        ("clients.baxter_sim.grasping.OTHER_ARM=1", "not a number"),
    ],
)
def test_refuses_anything_else(text: str, why: str) -> None:
    with pytest.raises(ValueError, match=why):
        apply_setting(text)


def test_the_command_line_refuses_report_seeds_before_building_a_scene(capsys) -> None:
    with pytest.raises(SystemExit) as stopped:
        main(["--seeds", "0-29"])
    assert stopped.value.code == 2
    assert "tuning seeds" in capsys.readouterr().err
