from __future__ import annotations

from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.training.reliability import (
    N_BINS,
    calibrated_ece,
    ece_interval,
    interval_of_report,
    main,
    plot_reliability,
    reliability,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def outcomes(p: float, n: int, right: int) -> tuple[list[float], list[bool]]:
    """``n`` predictions of ``p`` of which the first ``right`` are right."""
    return [p] * n, [True] * right + [False] * (n - right)


def joined(*parts: tuple[list[float], list[bool]]) -> tuple[list[float], list[bool]]:
    return [p for part in parts for p in part[0]], [y for part in parts for y in part[1]]


@pytest.mark.parametrize(
    ("predictions", "expected_ece"),
    [
        pytest.param(outcomes(0.25, 8, 2), 0.0, id="calibrated-one-bin"),
        pytest.param(outcomes(0.9, 10, 5), 0.4, id="overconfident"),
        pytest.param(outcomes(0.1, 10, 6), 0.5, id="underconfident"),
        pytest.param(joined(outcomes(0.1, 10, 1), outcomes(0.7, 10, 7)), 0.0, id="calibrated-two-bins"),
        # Each half is 0.1 off: the weighted mean is 0.1.
        pytest.param(joined(outcomes(0.1, 10, 0), outcomes(0.9, 10, 10)), 0.1, id="both-ends-off"),
        # 30 of 40 at 0.5 right 15 times (0 off), 10 at 0.95 never right (0.95 off): 10/40 · 0.95.
        pytest.param(joined(outcomes(0.5, 30, 15), outcomes(0.95, 10, 0)), 0.2375, id="weighted"),
    ],
)
def test_expected_calibration_error(predictions: tuple[list[float], list[bool]], expected_ece: float) -> None:
    probabilities, correct = predictions
    result = reliability(probabilities, correct)
    assert result["ece"] == pytest.approx(expected_ece, abs=1e-4)
    assert result["count"] == len(probabilities)
    assert result["accuracy"] == pytest.approx(np.mean(correct), abs=1e-4)


@pytest.mark.parametrize(
    ("probability", "expected_bin"),
    [
        pytest.param(0.0, 0, id="zero"),
        pytest.param(0.3, 3, id="lower-edge"),
        pytest.param(0.349, 3, id="inside"),
        pytest.param(0.7, 7, id="edge-seven"),
        pytest.param(1.0, N_BINS - 1, id="one-in-last-bin"),
    ],
)
def test_bin_of_a_prediction(probability: float, expected_bin: int) -> None:
    bins = reliability([probability], [True])["bins"]
    assert [b["count"] for b in bins] == [int(i == expected_bin) for i in range(N_BINS)]
    assert bins[expected_bin]["low"] <= probability <= bins[expected_bin]["high"]


@pytest.mark.parametrize(("seed", "n", "n_bins"), [(0, 1, 10), (1, 57, 10), (2, 1000, 5), (3, 1000, 20)])
def test_bin_counts_sum_to_n(seed: int, n: int, n_bins: int) -> None:
    rng = np.random.default_rng(seed)
    probabilities = rng.uniform(0.0, 1.0, n)
    result = reliability(probabilities.tolist(), (rng.random(n) < probabilities).tolist(), bins=n_bins)
    assert len(result["bins"]) == n_bins
    assert sum(b["count"] for b in result["bins"]) == n
    assert 0.0 <= result["ece"] <= 1.0
    assert result["mean_probability"] == pytest.approx(probabilities.mean(), abs=1e-4)
    for b in result["bins"]:
        assert (b["confidence"] is None) is (b["count"] == 0)
        if b["count"]:
            assert b["low"] - 1e-4 <= b["confidence"] <= b["high"] + 1e-4


@pytest.mark.parametrize(
    ("probabilities", "correct", "outcome"),
    [
        pytest.param([0.2, 0.8], [False, True], nullcontext(), id="valid"),
        pytest.param([], [], pytest.raises(ValueError, match="non-empty"), id="empty"),
        pytest.param([0.2, 0.8], [True], pytest.raises(ValueError, match="matching"), id="mismatched"),
        pytest.param([[0.2, 0.8]], [[False, True]], pytest.raises(ValueError, match="1-D"), id="two-d"),
        pytest.param([0.2, 1.1], [False, True], pytest.raises(ValueError, match=r"\[0, 1\]"), id="above-one"),
        pytest.param([-0.1, 0.8], [False, True], pytest.raises(ValueError, match=r"\[0, 1\]"), id="below-zero"),
        pytest.param([np.nan, 0.8], [False, True], pytest.raises(ValueError, match=r"\[0, 1\]"), id="nan"),
    ],
)
def test_reliability_validation(
    probabilities: list[Any], correct: list[Any], outcome: AbstractContextManager[Any]
) -> None:
    with outcome:
        assert reliability(probabilities, correct)["count"] == len(probabilities)


@pytest.mark.parametrize(
    "predictions",
    [
        pytest.param(outcomes(0.9, 10, 5), id="one-bin"),
        pytest.param(joined(outcomes(0.05, 20, 2), outcomes(0.55, 30, 12), outcomes(1.0, 5, 5)), id="three-bins"),
    ],
)
def test_plot_reliability_writes_a_png(tmp_path: Path, predictions: tuple[list[float], list[bool]]) -> None:
    path = tmp_path / "reliability.png"
    plot_reliability(reliability(*predictions), str(path), title="test")
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    assert path.stat().st_size > 1000


def test_a_sure_and_right_predictor_has_no_ece_and_no_spread() -> None:
    p = [1.0, 0.0, 1.0, 0.0, 1.0]
    y = [True, False, True, False, True]
    assert ece_interval(p, y, ["a", "a", "b", "c", "c"], resamples=200) == (0.0, 0.0)
    assert calibrated_ece(p, draws=200) == (0.0, 0.0, 0.0)


def test_resampling_whole_objects_widens_the_interval_when_their_views_agree() -> None:
    # 10 objects × 6 views at p = 0.6; each object's views are all right or all wrong (6 of 10 right).
    p = [0.6] * 60
    y = [k < 6 for k in range(10) for _ in range(6)]
    groups = [f"object{k}" for k in range(10) for _ in range(6)]
    by_image = ece_interval(p, y, resamples=500)
    by_object = ece_interval(p, y, groups, resamples=500)
    assert by_object[1] - by_object[0] > 1.5 * (by_image[1] - by_image[0])
    assert ece_interval(p, y, groups, resamples=500) == by_object  # seeded
    with pytest.raises(ValueError, match="one group per prediction"):
        ece_interval(p, y, groups[:10])


def test_a_calibrated_predictor_on_few_images_shows_an_ece_well_above_zero() -> None:
    rng = np.random.default_rng(0)
    p = rng.uniform(0.05, 0.95, 40)
    low, middle, high = calibrated_ece(p, draws=500)
    assert 0.0 < low < middle < high
    assert middle > 0.05  # 40 predictions: chance alone puts the binned ECE past the 0.05
    assert calibrated_ece(np.repeat(p, 50), draws=100)[1] < middle / 3  # shrinks with the count


def test_the_interval_of_a_written_report(tmp_path: Path, capsys) -> None:
    images = tmp_path / "images.csv"
    rows = ["sample_id,object_id,dataset,found,correct,probability"]
    rows += [f"c{k},obj{k % 4},cornell,True,{k % 3 != 0},0.7" for k in range(12)]
    rows += ["j0,jar,jacquard,True,True,0.9", "j1,jar,jacquard,False,False,0.0"]
    images.write_text("\n".join(rows) + "\n")
    cornell = interval_of_report(images, ["cornell"])
    assert (cornell["images"], cornell["objects"], cornell["datasets"]) == (12, 4, ["cornell"])
    assert cornell["ece"] == reliability([0.7] * 12, [k % 3 != 0 for k in range(12)])["ece"]
    low, high = cornell["ece_95ci_objects"]
    assert 0.0 <= low <= high
    assert interval_of_report(images)["images"] == 13  # the image with no object found is left out
    with pytest.raises(ValueError, match="no found image of baxter-sim"):
        interval_of_report(images, ["baxter-sim"])
    assert main([str(images), "--dataset", "jacquard"]) == 0
    assert '"images": 1' in capsys.readouterr().out
