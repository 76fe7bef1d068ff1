from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.core.detector import DetectorConfig
from app.datasets.synthetic import write_cornell_folder
from app.store import ModelStore
from app.training.evaluate import main
from app.training.train import ForestConfig, TrainingConfig, train_model
from tests.factories import make_scene


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("data")
    write_cornell_folder([make_scene(seed=700 + k, n_objects=1) for k in range(6)], root)
    return root


def test_evaluate_a_stored_model(dataset: Path, tmp_path: Path) -> None:
    samples = [make_scene(seed=800 + k, n_objects=1, sample_id=f"m{k}").sample for k in range(6)]
    model, _ = train_model(samples, TrainingConfig(forest=ForestConfig(n_estimators=8), n_jobs=1))
    ModelStore(tmp_path / "store").publish("grasp-forest", model, {})
    out = tmp_path / "eval"
    argv = ["--dataset", str(dataset), "--model", "latest", "--store", str(tmp_path / "store"), "--out", str(out)]
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["images"] == 6 and summary["meta"]["first_step_weight"] == DetectorConfig().first_step_weight
    rates = summary["rates"]
    assert 0.0 <= rates["correct"] <= rates["correct_top_k"] <= 1.0
    assert rates["correct"] <= rates["recall_at_k"]  # a right best grasp is a right candidate
    assert summary["latency_ms"]["median"] > 0
    lines = (out / "images.csv").read_text().splitlines()
    assert len(lines) == 7 and lines[0].startswith("sample_id,object_id,fold,found,correct")
    failures = list(out.glob("failure_*.png"))
    assert len(failures) == round(6 * (1 - rates["correct"]))


def test_evaluate_by_cross_validation(dataset: Path, tmp_path: Path) -> None:
    config = tmp_path / "small.json"
    config.write_text(json.dumps({"forest": {"n_estimators": 8}, "n_jobs": 1, "search_rounds": 0}))
    out = tmp_path / "cv"
    argv = ["--dataset", str(dataset), "--folds", "3", "--config", str(config), "--out", str(out), "--overlays", "0"]
    assert main([*argv, "--first-step-weight", "0"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["meta"]["mode"] == "3-fold image-wise CV" and summary["images"] == 6
    assert (
        summary["meta"]["first_step_weight"] == 0.0
        and "first-step weight in the ranking 0." in (out / "summary.md").read_text()
    )
    folds = {line.split(",")[2] for line in (out / "images.csv").read_text().splitlines()[1:]}
    assert folds == {"0", "1", "2"}
    assert not list(out.glob("failure_*.png"))


def test_evaluate_refuses_missing_inputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--dataset", str(tmp_path / "none"), "--model", "latest"]) == 2
    assert "not found" in capsys.readouterr().err
