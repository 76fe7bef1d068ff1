from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest

from app.datasets.__main__ import main
from app.datasets.synthetic import write_cornell_folder
from tests.factories import make_scene


@pytest.fixture(scope="module")
def cornell_folder(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:
    root = tmp_path_factory.mktemp("cornell")
    scenes = [make_scene(seed, sample_id=f"s{seed}") for seed in (1, 2)]
    write_cornell_folder(scenes, root)
    return root, scenes


def test_summary_json(cornell_folder, capsys: pytest.CaptureFixture[str]) -> None:
    root, scenes = cornell_folder
    assert main(["summary", str(root), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["images"] == 2
    assert summary["positives"] == sum(len(s.sample.positives) for s in scenes)
    assert summary["negatives"] == sum(len(s.sample.negatives) for s in scenes)
    assert summary["skipped_positives"] == 0
    assert 0.6 < summary["depth_min_m"] < summary["depth_max_m"] < 0.8


def test_summary_text(cornell_folder, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["summary", str(cornell_folder[0])]) == 0
    assert "positive rectangles:" in capsys.readouterr().out


def test_render_writes_side_by_side_overlays(cornell_folder, tmp_path: Path) -> None:
    root, _ = cornell_folder
    assert main(["render", str(root), str(tmp_path), "--limit", "1"]) == 0
    written = sorted(tmp_path.glob("*.png"))
    assert [p.name for p in written] == ["pcd0100.png"]
    overlay = cv2.imread(str(written[0]))
    original = cv2.imread(str(root / "pcd0100r.png"))
    assert overlay.shape == (480, 1280, 3)
    assert (overlay[:, :640] != original).any(), "rectangles are drawn"


def test_bad_path_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["summary", str(tmp_path / "missing")]) == 2
    assert "not found" in capsys.readouterr().err


@pytest.mark.real_data
def test_real_summary(cornell_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["summary", str(cornell_dir), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["positives_in_files"], summary["skipped_positives"], summary["negatives"]) == (327, 1, 202)
