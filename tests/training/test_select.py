from __future__ import annotations

from pathlib import Path

import pytest

from app.datasets.synthetic import write_cornell_folder
from app.training.labelled_features import training_rows
from app.training.select import BETAS, density_metrics, main, run_study
from tests.factories import make_scene


def test_density_metrics_reproduce_the_thesis_d1_and_d2() -> None:
    metrics = density_metrics(n_rows=5000, n_features=2110, n_classes=2)
    assert metrics["D1"] == pytest.approx(1.112, abs=1e-3)
    assert metrics["D2"] == pytest.approx(1.022, abs=1e-3)
    assert metrics["D3"] == pytest.approx(0.969, abs=1e-3)  # our reading; the thesis prints 0.9621


@pytest.fixture(scope="module")
def study():
    samples = [make_scene(seed=120 + k, sample_id=f"s{k}").sample for k in range(6)]
    rows = training_rows(samples, seed=0)
    return run_study(rows, quick=True, folds=3, seed=0, n_jobs=1), rows


def test_quick_study_table(study) -> None:
    (table, fold_rows), rows = study
    models = {e["model"] for e in table}
    assert {"svm linear", "adaboost", "rf gini 11", "wrf gini 11 w=thesis", "wrf gini 11 w=none"} <= models
    for entry in table:
        assert 0.0 <= entry["accuracy"] <= 1.0 and 0.0 <= entry["roc_auc"] <= 1.0
        assert 0.0 < entry["c"] <= 1.0
        assert entry[f"Z_beta{BETAS[-1]}"] == pytest.approx(entry["mean_estimate"] + BETAS[-1] * entry["c"])
    assert max(e["c"] for e in table) == pytest.approx(1.0)  # the fastest model
    # Every fold row tests on un-mirrored rows only: three folds cover each original row once per model.
    svm_rows = [r for r in fold_rows if r["model"] == "svm linear"]
    assert sum(len(r["truth"]) for r in svm_rows) == int((~rows.mirrored).sum())


def test_the_weighted_forest_variants_share_their_trees(study) -> None:
    (table, _), _ = study
    sizes = {(e["model"], e["size"]) for e in table if e["model"].startswith("wrf")}
    for weighting in ("none", "accuracy", "thesis"):
        assert (f"wrf gini 11 w={weighting}", 16) in sizes
    fit = {e["model"]: e["fit_s"] for e in table if e["size"] == 16 and e["model"].startswith("wrf")}
    assert len(set(fit.values())) == 1  # one fit, read three ways


def test_cli_quick_writes_the_report(tmp_path: Path) -> None:
    write_cornell_folder([make_scene(seed=140 + k) for k in range(6)], tmp_path / "data")
    out = tmp_path / "selection"
    assert (
        main(["--dataset", str(tmp_path / "data"), "--out", str(out), "--quick", "--folds", "3", "--n-jobs", "1"]) == 0
    )
    for name in (
        "results.csv",
        "results.md",
        "results.json",
        "confusion_matrices.png",
        "roc_curves.png",
        "z_vs_beta.png",
    ):
        assert (out / name).stat().st_size > 0, name
    assert "| svm linear |" in (out / "results.md").read_text()


def test_cli_refuses_a_missing_dataset(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--dataset", str(tmp_path / "nothing"), "--quick"]) == 2
    assert "not found" in capsys.readouterr().err


@pytest.mark.real_data
def test_quick_study_on_cornell(cornell_dir: Path, tmp_path: Path) -> None:
    assert main(["--dataset", str(cornell_dir), "--out", str(tmp_path), "--quick", "--n-jobs", "1"]) == 0
    assert "rf gini 11" in (tmp_path / "results.md").read_text()
