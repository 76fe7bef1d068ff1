from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.datasets.synthetic import write_cornell_folder
from app.training.feature_report import main, mean_strip_histograms, separability
from app.training.labelled_features import labelled_features
from tests.factories import make_scene


@pytest.fixture(scope="module")
def synthetic_features():
    return labelled_features([make_scene(seed=40 + k, sample_id=f"s{k}").sample for k in range(6)])


def test_labelled_features_rows(synthetic_features) -> None:
    data = synthetic_features
    assert data.features.shape == (len(data.labels), 2110)
    assert set(np.unique(data.labels)) == {0, 1}
    assert len(set(data.sample_ids)) == 6


def test_separability_table(synthetic_features) -> None:
    table = separability(synthetic_features)
    assert table["all"]["features"] == 2110
    assert sum(r["features"] for g, r in table.items() if g != "all") == 2110
    assert all(0.0 <= r["auc"] <= 1.0 for r in table.values())
    # Synthetic positives close across an object and negatives mostly miss it: the depth cue tells them apart.
    assert table["cloud.depth"]["auc"] > 0.7


def test_mean_strip_histograms_are_distributions(synthetic_features) -> None:
    means = mean_strip_histograms(synthetic_features, "cloud.depth")
    for histogram in means.values():
        assert histogram.shape == (3, 15)
        np.testing.assert_allclose(histogram.sum(axis=1), 1.0, atol=1e-5)
    with pytest.raises(ValueError, match="not a strip-histogram channel"):
        mean_strip_histograms(synthetic_features, "vfh")


def test_cli_writes_the_report(tmp_path: Path) -> None:
    scenes = [make_scene(seed=60 + k) for k in range(5)]
    write_cornell_folder(scenes, tmp_path / "data")
    out = tmp_path / "report"
    assert main(["--dataset", str(tmp_path / "data"), "--out", str(out)]) == 0
    report = json.loads((out / "separability.json").read_text())
    assert report["groups"]["all"]["features"] == 2110
    assert "| cloud.depth |" in (out / "separability.md").read_text()
    assert len(list(out.glob("hist_*.png"))) == 3


def test_cli_reports_a_missing_dataset(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--dataset", str(tmp_path / "nothing"), "--out", str(tmp_path)]) == 2
    assert "not found" in capsys.readouterr().err
