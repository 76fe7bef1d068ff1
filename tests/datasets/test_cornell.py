from __future__ import annotations

import json
import logging
from contextlib import nullcontext
from pathlib import Path

import numpy as np
import pytest

from app.core.rectangles import GraspRectangle
from app.core.rgbd import CameraIntrinsics, depth_to_range
from app.datasets.cornell import CornellDataset, read_rectangles, write_rectangles
from app.datasets.summary import summarise
from app.datasets.synthetic import write_cornell_folder
from app.errors import AnnotationFormatError, DatasetError, DatasetNotFoundError
from tests.factories import make_scene


@pytest.fixture(scope="module")
def small_scenes():
    return [make_scene(seed, small=True, sample_id=f"s{seed}") for seed in range(3)]


@pytest.mark.parametrize(
    ("depth_format", "nested"),
    [
        pytest.param("tiff", False, id="flat-tiff"),
        pytest.param("tiff", True, id="nested-tiff"),
        pytest.param("pcd", False, id="flat-pcd-only"),
        pytest.param("both", True, id="nested-both"),
    ],
)
def test_reads_what_the_generator_writes(tmp_path: Path, small_scenes, depth_format: str, nested: bool) -> None:
    ids = write_cornell_folder(small_scenes, tmp_path, depth_format=depth_format, nested=nested)
    dataset = CornellDataset(tmp_path, intrinsics=small_scenes[0].sample.frame.intrinsics)
    assert dataset.sample_ids == ids == ["pcd0100", "pcd0101", "pcd0102"]
    assert len(dataset.background_paths()) == 3
    for scene, sample in zip(small_scenes, dataset, strict=True):
        truth = scene.sample
        assert sample.object_id == truth.object_id
        assert len(sample.positives) == len(truth.positives) and len(sample.negatives) == len(truth.negatives)
        for read, written in zip(sample.positives + sample.negatives, truth.positives + truth.negatives, strict=True):
            np.testing.assert_allclose(read.as_array(), written.as_array(), atol=2e-3)  # 3 decimals in the files
        np.testing.assert_array_equal(sample.frame.rgb, truth.frame.rgb)
        # Range (TIFF, float32) or millimetre points (PCD, 4 decimals) back to camera z: sub-millimetre.
        np.testing.assert_array_equal(np.isnan(sample.frame.depth_m), np.isnan(truth.frame.depth_m))
        np.testing.assert_allclose(sample.frame.depth_m, truth.frame.depth_m, atol=1e-4, equal_nan=True)


def _write(path: Path, text: str) -> Path:
    path.write_bytes(text.encode("ascii"))
    return path


@pytest.mark.parametrize(
    ("text", "expected_count", "expected_skipped", "outcome"),
    [
        pytest.param("0 0\r\n10 0\r\n10 5\r\n0 5\r\n", 1, 0, nullcontext(), id="crlf"),
        pytest.param("0 0\n10 0\n10 5\n0 5\nNaN NaN\n1 1\n2 2\nNaN NaN\n", 1, 1, nullcontext(), id="nan-skipped"),
        pytest.param("", 0, 0, nullcontext(), id="empty-file"),
        pytest.param(
            "0 0\n10 0\n10 5\n", 0, 0, pytest.raises(AnnotationFormatError, match="multiple of 4"), id="incomplete"
        ),
        pytest.param("0 0 0\n", 0, 0, pytest.raises(AnnotationFormatError, match="expected 'x y'"), id="3-values"),
        pytest.param("a b\n", 0, 0, pytest.raises(AnnotationFormatError, match="not two numbers"), id="text"),
    ],
)
def test_read_rectangles(tmp_path: Path, text: str, expected_count: int, expected_skipped: int, outcome) -> None:
    path = _write(tmp_path / "pcd0001cpos.txt", text)
    with outcome:
        rectangles, skipped = read_rectangles(path)
        assert (len(rectangles), skipped) == (expected_count, expected_skipped)


def test_nan_rectangle_is_logged(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    path = _write(tmp_path / "x.txt", "NaN NaN\n1 1\n2 2\nNaN NaN\n")
    with caplog.at_level(logging.WARNING):
        assert read_rectangles(path) == ([], 1)
    assert "skipping rectangle 0" in caplog.text


def test_write_rectangles_uses_crlf(tmp_path: Path) -> None:
    path = tmp_path / "r.txt"
    write_rectangles(path, [GraspRectangle(10, 20, 0.3, 30, 12)])
    assert path.read_bytes().count(b"\r\n") == 4


def test_missing_and_empty_folders(tmp_path: Path) -> None:
    with pytest.raises(DatasetNotFoundError, match="not found"):
        CornellDataset(tmp_path / "nope")
    with pytest.raises(DatasetNotFoundError, match="no Cornell samples"):
        CornellDataset(tmp_path)


def test_missing_depth_and_rectangles(tmp_path: Path, small_scenes) -> None:
    write_cornell_folder(small_scenes[:1], tmp_path)
    (tmp_path / "pcd0100cneg.txt").unlink()
    dataset = CornellDataset(tmp_path)
    assert dataset.load("pcd0100").negatives == ()  # negatives are optional
    (tmp_path / "pcd0100cpos.txt").unlink()
    with pytest.raises(DatasetError, match="missing rectangle file"):
        dataset.load("pcd0100")
    (tmp_path / "pcd0100d.tiff").unlink()
    with pytest.raises(DatasetError, match="neither"):
        dataset.load("pcd0100")
    with pytest.raises(DatasetNotFoundError, match="pcd9999"):
        dataset.load("pcd9999")


def test_object_ids_from_z_txt_win_over_csv(tmp_path: Path, small_scenes) -> None:
    write_cornell_folder(small_scenes[:2], tmp_path)
    (tmp_path / "processedData").mkdir()
    (tmp_path / "processedData" / "z.txt").write_text("100 7 remote\n0101 8 mug handle\n", encoding="ascii")
    dataset = CornellDataset(tmp_path)
    assert [dataset.object_id(i) for i in dataset.sample_ids] == ["7", "8"]


def test_objects_csv_needs_its_columns(tmp_path: Path, small_scenes) -> None:
    write_cornell_folder(small_scenes[:1], tmp_path)
    (tmp_path / "objects.csv").write_text("id,name\npcd0100,x\n", encoding="utf-8")
    with pytest.raises(AnnotationFormatError, match="sample,object"):
        CornellDataset(tmp_path)


@pytest.mark.real_data
def test_real_cornell_counts(cornell_dir: Path, caplog: pytest.LogCaptureFixture) -> None:
    dataset = CornellDataset(cornell_dir)
    assert len(dataset) == 70
    with caplog.at_level(logging.WARNING):
        summary = summarise(dataset)
    assert summary.images == 70
    assert summary.positives_in_files == 327 and summary.skipped_positives == 1
    assert summary.negatives_in_files == 202 and summary.skipped_negatives == 0
    assert summary.objects == 19
    assert "pcd0165cpos.txt" in caplog.text
    # Camera z of a table 0.8-2 m from the robot base, seen as a Kinect range image.
    assert 0.25 < summary.depth_min_m < summary.depth_max_m < 2.1


@pytest.mark.real_data
def test_real_cornell_rectangles_round_trip(cornell_dir: Path) -> None:
    worst_label_residual = 0.0
    for path in sorted(cornell_dir.glob("pcd*c*.txt")):
        raw = np.loadtxt(path, ndmin=2).reshape(-1, 4, 2) if path.stat().st_size else np.empty((0, 4, 2))
        for corners in raw[np.isfinite(raw).all(axis=(1, 2))]:
            rect = GraspRectangle.from_cornell(corners)
            # The representation itself round-trips exactly: corners → rectangle → corners.
            again = GraspRectangle.from_cornell(rect.corners())
            np.testing.assert_allclose(again.corners(), rect.corners(), atol=1e-6)
            # The labels are parallelograms up to ~2° off square, so they sit within ~1 px of their fit, vertex by
            # vertex in the file's order (edge 0→1 is the closing axis, possibly reversed by the half-turn).
            fitted = rect.corners()
            residual = min(np.abs(np.roll(fitted, shift, axis=0) - corners).max() for shift in (0, 2))
            mirrored = min(np.abs(np.roll(fitted[::-1], shift, axis=0) - corners).max() for shift in (0, 2))
            worst_label_residual = max(worst_label_residual, min(residual, mirrored))
    assert worst_label_residual < 1.0


def _described(tmp_path: Path, small_scenes, description: object) -> Path:
    """The generator's folder (range TIFFs) with a ``dataset.json`` beside it (a string is written as it is)."""
    write_cornell_folder(small_scenes, tmp_path)
    text = description if isinstance(description, str) else json.dumps(description)
    (tmp_path / "dataset.json").write_text(text, encoding="utf-8")
    return tmp_path


def test_a_description_names_the_dataset_and_its_camera(tmp_path: Path, small_scenes) -> None:
    intrinsics = small_scenes[0].sample.frame.intrinsics
    camera = {"fx": intrinsics.fx, "fy": intrinsics.fy, "cx": intrinsics.cx, "cy": intrinsics.cy}
    dataset = CornellDataset(_described(tmp_path, small_scenes, {"name": "baxter-sim", "intrinsics": camera}))
    assert dataset.intrinsics == intrinsics
    sample = dataset.load("pcd0100")
    assert sample.dataset == "baxter-sim"
    np.testing.assert_allclose(sample.frame.depth_m, small_scenes[0].sample.frame.depth_m, atol=1e-4, equal_nan=True)


def test_a_described_z_depth_is_read_as_it_is(tmp_path: Path, small_scenes) -> None:
    """With ``depth_kind: z`` the TIFF is camera z: the generator's range comes back unconverted, i.e. larger off
    the optical axis than the true z."""
    intrinsics = small_scenes[0].sample.frame.intrinsics
    camera = {"fx": intrinsics.fx, "fy": intrinsics.fy, "cx": intrinsics.cx, "cy": intrinsics.cy}
    root = _described(tmp_path, small_scenes, {"name": "sim", "intrinsics": camera, "depth_kind": "z"})
    read = CornellDataset(root).load("pcd0100").frame.depth_m
    truth = small_scenes[0].sample.frame.depth_m
    np.testing.assert_allclose(read, depth_to_range(truth, intrinsics), atol=1e-6, equal_nan=True)
    assert np.nanmax(read - truth) > 1e-3


def test_without_a_description_a_folder_is_cornell_with_its_kinect(tmp_path: Path, small_scenes) -> None:
    write_cornell_folder(small_scenes, tmp_path)
    dataset = CornellDataset(tmp_path)
    assert dataset.intrinsics == CameraIntrinsics.preset("kinect_v1")
    assert dataset.load("pcd0100").dataset == "cornell"


@pytest.mark.parametrize(
    ("description", "message"),
    [
        pytest.param("{not json", "not JSON", id="not-json"),
        pytest.param("[" * 100_000 + "]" * 100_000, "not JSON", id="nested-too-deep"),
        pytest.param([1, 2], "JSON object", id="a-list"),
        pytest.param({"name": "Baxter Sim"}, "'name'", id="bad-name"),
        pytest.param({"name": 3}, "'name'", id="name-not-text"),
        pytest.param({"depth_kind": "disparity"}, "'depth_kind'", id="bad-depth-kind"),
        pytest.param({"intrinsics": [1, 2, 3, 4]}, "'intrinsics'", id="intrinsics-a-list"),
        pytest.param({"intrinsics": {"fx": 1, "fy": 1, "cx": 0}}, "'intrinsics'", id="intrinsics-missing-cy"),
        pytest.param({"intrinsics": {"fx": "1", "fy": 1, "cx": 0, "cy": 0}}, "finite numbers", id="fx-text"),
        pytest.param({"intrinsics": {"fx": True, "fy": 1, "cx": 0, "cy": 0}}, "finite numbers", id="fx-bool"),
        pytest.param(
            {"intrinsics": {"fx": -5, "fy": 1, "cx": 0, "cy": 0}}, "focal lengths must be in", id="fx-negative"
        ),
    ],
)
def test_a_bad_description_names_the_file_and_field(tmp_path: Path, small_scenes, description, message) -> None:
    root = _described(tmp_path, small_scenes, description)
    with pytest.raises(AnnotationFormatError, match=message) as raised:
        CornellDataset(root)
    assert "dataset.json" in str(raised.value)
