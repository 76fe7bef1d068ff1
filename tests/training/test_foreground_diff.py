from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from app.core.foreground import LEGACY_FOREGROUND, ForegroundConfig
from app.core.rgbd import RGBDFrame
from app.training.foreground_diff import foreground_diff, main
from tests.factories import make_scene


@pytest.fixture(scope="module")
def samples():
    """Synthetic scenes without their background image (their foreground from depth and colour, then)."""
    found = []
    for k in range(3):
        sample = make_scene(seed=700 + k, n_objects=1, sample_id=f"d{k}").sample
        frame = RGBDFrame(rgb=sample.frame.rgb, depth_m=sample.frame.depth_m, intrinsics=sample.frame.intrinsics)
        found.append(dataclasses.replace(sample, frame=frame))
    return found


def test_the_same_config_finds_every_frame_the_same(samples) -> None:
    result = foreground_diff(samples, ForegroundConfig(), ForegroundConfig(contrast_mads=8.0))
    assert result["frames"] == result["same"] == 3 and result["differ"] == []


def test_another_foreground_lists_the_frames_it_changes(samples) -> None:
    result = foreground_diff(samples, ForegroundConfig(), LEGACY_FOREGROUND)
    assert result["same"] + len(result["differ"]) == 3 and result["differ"]
    for row in result["differ"]:
        assert row["sample_id"].startswith("d") and set(row) == {"sample_id", "area_before_px", "area_after_px"}


def test_the_command_refuses_a_missing_folder_and_unknown_fields(tmp_path: Path, capsys) -> None:
    missing = tmp_path / "no-such-folder"
    assert main(["--dataset", str(missing), "--after", "{}"]) == 2
    assert main(["--dataset", str(missing), "--after", '{"no_such_field": 1}']) == 2
    assert capsys.readouterr().err.count("error:") == 2


@pytest.mark.real_data
def test_the_command_runs_on_a_cornell_folder(cornell_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "diff.json"
    assert main(["--dataset", str(cornell_dir), "--after", '{"border_pieces": true}', "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    # On the development frames border pieces change pcd0145 alone (reports/studies/README.md, "Border pieces").
    assert [row["sample_id"] for row in result["differ"]] == ["pcd0145"]
    assert result["differ"][0]["area_after_px"] > 10 * result["differ"][0]["area_before_px"]
