from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from app.datasets.synthetic import write_cornell_folder, write_jacquard_folder
from app.store import ModelStore
from app.training.cross_dataset import main as cross_main
from app.training.evaluate import main
from app.training.reliability import ece_interval, reliability
from app.training.train import ForestConfig, TrainingConfig, train_model
from tests.factories import make_scene

SMALL = {"forest": {"n_estimators": 8}, "n_jobs": 1, "search_rounds": 0, "ranking_folds": 0}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("data")
    write_cornell_folder([make_scene(seed=700 + k, n_objects=1) for k in range(6)], root)
    return root


@pytest.fixture(scope="module")
def jacquard(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("jacquard")
    write_jacquard_folder([make_scene(seed=720 + k, n_objects=1, small=True) for k in range(3)], root)
    return root


@pytest.fixture
def config(tmp_path: Path) -> Path:
    path = tmp_path / "small.json"
    path.write_text(json.dumps(SMALL))
    return path


def test_evaluate_a_stored_model(dataset: Path, tmp_path: Path) -> None:
    samples = [make_scene(seed=800 + k, n_objects=1, sample_id=f"m{k}").sample for k in range(6)]
    model, _ = train_model(samples, TrainingConfig(forest=ForestConfig(n_estimators=8), n_jobs=1, ranking_folds=0))
    ModelStore(tmp_path / "store").publish("grasp-forest", model, {})
    out = tmp_path / "eval"
    argv = ["--dataset", str(dataset), "--model", "latest", "--store", str(tmp_path / "store"), "--out", str(out)]
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["images"] == 6 and summary["meta"]["first_step_weight"] is None
    rates = summary["rates"]
    assert 0.0 <= rates["correct"] <= rates["correct_top_k"] <= 1.0
    assert rates["correct"] <= rates["recall_at_k"]  # a right best grasp is a right candidate
    assert summary["latency_ms"]["median"] > 0
    assert summary["calibration"]["best_grasp"]["count"] == 6
    lines = (out / "images.csv").read_text().splitlines()
    assert len(lines) == 7 and lines[0].startswith("sample_id,object_id,dataset,fold,test_scale,found,correct")
    # Every miss gets its overlay (no cap by default), and the reliability diagram is drawn.
    assert len(list(out.glob("failure_*.png"))) == 6 - summary["correct_images"]
    assert (out / "reliability.png").read_bytes().startswith(b"\x89PNG")


def test_the_plain_search_is_asked_for_by_a_flag(dataset: Path, tmp_path: Path) -> None:
    """Detection shares the first step's candidates out among the openings by default; ``--plain-search`` measures
    the plain top candidates instead (the thesis's search, and the figures of earlier stops), and the report says
    which."""
    samples = [make_scene(seed=800 + k, n_objects=1, sample_id=f"m{k}").sample for k in range(6)]
    model, _ = train_model(samples, TrainingConfig(forest=ForestConfig(n_estimators=8), n_jobs=1, ranking_folds=0))
    ModelStore(tmp_path / "store").publish("grasp-forest", model, {})
    described = {}
    for flags in ([], ["--plain-search"]):
        out = tmp_path / ("plain" if flags else "quota")
        argv = ["--dataset", str(dataset), "--model", "latest", "--store", str(tmp_path / "store"), "--out", str(out)]
        assert main([*argv, "--overlays", "0", *flags]) == 0
        described[bool(flags)] = json.loads((out / "summary.json").read_text())["meta"]["detector"]
    assert "shared out among the openings" in described[False]
    assert "shared out among the openings" not in described[True]


def test_evaluate_by_object_wise_cross_validation_over_two_datasets(
    dataset: Path, jacquard: Path, config: Path, tmp_path: Path
) -> None:
    out = tmp_path / "cv"
    argv = ["--dataset", str(dataset), "--dataset", str(jacquard), "--folds", "3", "--config", str(config)]
    assert main([*argv, "--out", str(out), "--overlays", "0", "--first-step-weight", "0"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["meta"]["mode"] == "3-fold object-wise CV" and summary["images"] == 9
    assert set(summary["per_dataset"]) == {"cornell", "jacquard"}
    assert summary["per_dataset"]["jacquard"]["images"] == 3
    # Each dataset's own calibration, from its images' best grasps as images.csv lists them.
    rows = list(csv.DictReader((out / "images.csv").read_text().splitlines()))
    for name, entry in summary["per_dataset"].items():
        mine = [r for r in rows if r["dataset"] == name and r["found"] == "True"]
        expected = reliability([float(r["probability"]) for r in mine], [r["correct"] == "True" for r in mine])
        assert entry["best_grasp_ece"] == pytest.approx(expected["ece"], abs=1e-4)
        groups = [r["object_id"] for r in mine]
        assert entry["best_grasp_ece_95ci_objects"] == list(
            ece_interval([float(r["probability"]) for r in mine], [r["correct"] == "True" for r in mine], groups)
        )
    low, high = summary["calibration"]["best_grasp"]["ece_95ci_objects"]
    assert 0.0 <= low <= high <= 1.0
    assert "first-step weight in the ranking 0" in (out / "summary.md").read_text()
    assert "bootstrap over objects" in (out / "summary.md").read_text()
    folds = {line.split(",")[3] for line in (out / "images.csv").read_text().splitlines()[1:]}
    assert folds <= {"0", "1", "2"} and len(folds) >= 2
    assert not list(out.glob("failure_*.png"))


def test_train_on_one_dataset_and_test_on_another(dataset: Path, jacquard: Path, config: Path, tmp_path: Path) -> None:
    out = tmp_path / "cross"
    argv = ["--dataset", str(jacquard), "--train-dataset", str(dataset), "--config", str(config), "--out", str(out)]
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["images"] == 3 and summary["meta"]["mode"].startswith("trained on")
    # Jacquard sample ids hold a "/": the overlays are written under file-safe names.
    assert len(list(out.glob("failure_*.png"))) == 3 - summary["correct_images"]


def test_the_lockbox_is_tested_only_on_locked_objects(dataset: Path, config: Path, tmp_path: Path) -> None:
    assert main(["--dataset", str(dataset), "--lockbox", "--config", str(config), "--out", str(tmp_path)]) == 2
    csv = dataset / "objects.csv"
    original = csv.read_text()
    try:
        rows = original.splitlines()
        rows[1] = rows[1].split(",")[0] + ",hairbrush"
        csv.write_text("\n".join(rows) + "\n")
        assert main(["--dataset", str(dataset), "--lockbox", "--config", str(config), "--out", str(tmp_path)]) == 0
    finally:
        csv.write_text(original)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["images"] == 1 and summary["meta"]["mode"].startswith("lockbox")


def test_evaluate_refuses_missing_inputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--dataset", str(tmp_path / "none"), "--model", "latest"]) == 2
    assert "not found" in capsys.readouterr().err


def test_the_cross_dataset_table(dataset: Path, jacquard: Path, config: Path, tmp_path: Path) -> None:
    argv = ["--cornell", str(dataset), "--jacquard", str(jacquard), "--folds", "3", "--config", str(config)]
    assert cross_main([*argv, "--out", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "summary.json").read_text())
    runs = {r["folder"]: r for r in report["runs"]}
    assert set(runs) == {"cornell_to_jacquard", "jacquard_to_cornell", "cornell_cv", "both_cv"}
    assert set(runs["cornell_to_jacquard"]["top1"]) == {"jacquard"}
    assert set(runs["both_cv"]["top1"]) == {"cornell", "jacquard"}
    assert "| Cornell → Jacquard |" in (tmp_path / "summary.md").read_text()


def test_test_frames_may_be_rescaled(dataset: Path, config: Path, tmp_path: Path) -> None:
    argv = ["--dataset", str(dataset), "--folds", "3", "--config", str(config), "--test-scales", "0.5,1"]
    assert main([*argv, "--out", str(tmp_path), "--overlays", "0", "--split", "image"]) == 0
    halved = json.loads((tmp_path / "test_scale_0.5" / "summary.json").read_text())
    same = json.loads((tmp_path / "test_scale_1" / "summary.json").read_text())
    assert halved["images"] == same["images"] == 6 and halved["meta"]["test_scale"] == 0.5
