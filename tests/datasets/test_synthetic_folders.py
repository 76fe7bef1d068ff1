"""Cornell-layout folders written by a synthetic data engine (issue #33): longer sample numbers, a camera per frame
(``intrinsics.csv``), and ``"synthetic": true``, whose frames train but never count in a real figure."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import tifffile

from app.datasets.cornell import CornellDataset
from app.datasets.synthetic import write_cornell_folder
from app.errors import AnnotationFormatError
from app.training import detection_cv
from app.training.labelled_features import training_rows
from app.training.train import ForestConfig, TrainingConfig
from tests.factories import make_scene


def _synthetic_folder(root: Path, *, cameras: str | None = None, first_number: int = 100000) -> Path:
    scenes = [make_scene(seed=900 + k, n_objects=1, sample_id=f"q{k}") for k in range(3)]
    write_cornell_folder(scenes, root, first_number=first_number)
    for tiff in root.glob("*d.tiff"):  # the engine writes camera z; write_cornell_folder writes Cornell's range
        tiff.unlink()
    for k, scene in enumerate(scenes):
        tifffile.imwrite(root / f"pcd{first_number + k}d.tiff", scene.sample.frame.depth_m)
    (root / "dataset.json").write_text(json.dumps({"name": "synth-test", "depth_kind": "z", "synthetic": True}))
    if cameras is not None:
        (root / "intrinsics.csv").write_text(cameras)
    return root


def test_a_synthetic_folder_reads_with_its_numbers_and_its_cameras(tmp_path: Path) -> None:
    cameras = "sample,fx,fy,cx,cy\npcd100001,600,610,320.5,241.5\n"
    dataset = CornellDataset(_synthetic_folder(tmp_path, cameras=cameras))
    assert dataset.sample_ids == ["pcd100000", "pcd100001", "pcd100002"]
    own, listed = dataset.load("pcd100000"), dataset.load("pcd100001")
    assert own.synthetic and own.partial_labels and not own.trial_labels and own.dataset == "synth-test"
    assert own.frame.intrinsics == dataset.intrinsics  # not listed: the folder's camera
    assert listed.frame.intrinsics is not None and (listed.frame.intrinsics.fx, listed.frame.intrinsics.cy) == (
        600.0,
        241.5,
    )
    assert own.positives and own.object_id


@pytest.mark.parametrize(
    ("cameras", "message"),
    [
        pytest.param("sample,fx,fy\npcd100000,1,1\n", "columns", id="missing-columns"),
        pytest.param("sample,fx,fy,cx,cy\npcd100000,abc,1,1,1\n", "intrinsics.csv:2", id="not-a-number"),
        pytest.param("sample,fx,fy,cx,cy\npcd100000,1e-40,1e-40,1,1\n", "focal lengths", id="absurd-focal"),
    ],
)
def test_a_malformed_camera_file_names_itself_and_its_line(tmp_path: Path, cameras: str, message: str) -> None:
    with pytest.raises(AnnotationFormatError, match=message):
        CornellDataset(_synthetic_folder(tmp_path, cameras=cameras))


def test_a_synthetic_frame_trains_but_is_never_tested(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    synthetic = list(CornellDataset(_synthetic_folder(tmp_path / "synth")))
    real = [make_scene(seed=950 + k, n_objects=1, sample_id=f"r{k}").sample for k in range(2)]
    trained_on: list[int] = []

    def train_model(samples, config):
        trained_on.append(len(samples))
        raise _StopError

    class _StopError(Exception):
        pass

    monkeypatch.setattr(detection_cv, "train_model", train_model)
    monkeypatch.setattr(detection_cv, "evaluate_image", lambda *args: pytest.fail("no test expected"))
    config = TrainingConfig(forest=ForestConfig(n_estimators=4), n_jobs=1)
    with pytest.raises(_StopError):
        detection_cv.train_and_test(real + synthetic, synthetic, config)
    assert trained_on == [5]  # every frame trains

    tested: list[str] = []
    monkeypatch.setattr(detection_cv, "train_model", lambda samples, config: (None, None))
    monkeypatch.setattr(
        detection_cv, "evaluate_image", lambda run, sample, top_k: tested.append(sample.sample_id) or {}
    )
    detection_cv.train_and_test(synthetic, real + synthetic, config, detector=lambda model: None)
    assert tested == ["r0", "r1"]


def test_a_synthetic_frames_labels_never_set_the_searched_sizes(tmp_path: Path) -> None:
    """Its rows are marked partial, as a robot's trials are: the sizes come from the labellers' images alone
    (a prototype's synthetic labels of another size distribution moved every candidate's size)."""
    synthetic = CornellDataset(_synthetic_folder(tmp_path)).load("pcd100000")
    rows = training_rows([synthetic], seed=0, mirror=True, mirror_trials=False)
    assert rows.trial_labels.all() and not rows.mirrored.any()  # partial, and unmirrored as trials are by default
