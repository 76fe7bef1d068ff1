from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import tifffile

from app.core.rectangles import GraspRectangle, angle_difference
from app.datasets.jacquard import JacquardDataset, read_grasps
from app.errors import AnnotationFormatError, DatasetError, DatasetNotFoundError

OBJECT = "0123abcd"


def _write_view(root: Path, view: int, *, theta_deg: float, with_mask: bool = True) -> None:
    """A 128x128 view of a bar whose long axis is at ``theta_deg + 90`` (image frame), grasped across it."""
    folder = root / OBJECT
    folder.mkdir(parents=True, exist_ok=True)
    prefix = folder / f"{view}_{OBJECT}_"
    mask = np.zeros((128, 128), np.uint8)
    long_axis = math.radians(theta_deg + 90)
    direction = np.array([math.cos(long_axis), math.sin(long_axis)])
    a, b = (np.array([64, 64]) + s * 40 * direction for s in (-1, 1))
    cv2.line(mask, tuple(int(v) for v in a), tuple(int(v) for v in b), 255, 12)
    rgb = np.where(mask[..., None] > 0, 40, 200).astype(np.uint8).repeat(3, axis=2)
    cv2.imwrite(f"{prefix}RGB.png", rgb)
    depth = np.where(mask > 0, 1.45, 1.5).astype(np.float32)
    tifffile.imwrite(f"{prefix}perfect_depth.tiff", depth, compression="lzw")
    stereo = depth.copy()
    stereo[:4, :4] = -1.0  # Jacquard's stereo holes
    tifffile.imwrite(f"{prefix}stereo_depth.tiff", stereo, compression="lzw")
    if with_mask:
        cv2.imwrite(f"{prefix}mask.png", mask)
    lines = [f"64;64;{theta_deg};40;{jaw}" for jaw in (8, 16)]
    Path(f"{prefix}grasps.txt").write_text("\n".join(lines) + "\n", encoding="ascii")


def _crosses_object(rect: GraspRectangle, mask: np.ndarray) -> bool:
    """Centre on the object and both closing-axis ends (the jaws' start) off it."""
    ux, uy = math.cos(rect.angle), math.sin(rect.angle)
    ends = [(rect.x + s * ux * rect.opening_px / 2, rect.y + s * uy * rect.opening_px / 2) for s in (-1, 1)]

    def on(x: float, y: float) -> bool:
        return bool(mask[round(y), round(x)])

    return on(rect.x, rect.y) and not any(on(x, y) for x, y in ends)


def _minor_axis_angle(mask: np.ndarray) -> float:
    ys, xs = np.nonzero(mask)
    eigenvalues, eigenvectors = np.linalg.eigh(np.cov(np.stack([xs, ys])))
    minor = eigenvectors[:, np.argmin(eigenvalues)]
    return math.atan2(minor[1], minor[0])


def test_reads_views_and_pins_the_angle_convention(tmp_path: Path) -> None:
    _write_view(tmp_path, 0, theta_deg=30.0)
    _write_view(tmp_path, 1, theta_deg=-50.0, with_mask=False)
    dataset = JacquardDataset(tmp_path)
    assert dataset.sample_ids == [f"{OBJECT}/0", f"{OBJECT}/1"]
    first = dataset.load(f"{OBJECT}/0")
    assert first.object_id == OBJECT and first.negatives == () and len(first.positives) == 2
    assert first.positives[0].angle == pytest.approx(math.radians(30.0))
    assert first.positives[0].opening_px == 40 and first.positives[1].jaw_px == 16
    assert first.mask is not None and _crosses_object(first.positives[0], first.mask)
    assert dataset.load(f"{OBJECT}/1").mask is None
    stereo = JacquardDataset(tmp_path, depth="stereo").load(f"{OBJECT}/0")
    assert np.isnan(stereo.frame.depth_m[:4, :4]).all()
    assert stereo.frame.intrinsics is None  # Jacquard publishes none


@pytest.mark.parametrize(
    ("line", "match"),
    [
        pytest.param("1;2;3;4", "expected", id="four-fields"),
        pytest.param("1;2;x;4;5", "five numbers", id="text"),
    ],
)
def test_malformed_grasp_lines(tmp_path: Path, line: str, match: str) -> None:
    path = tmp_path / "g.txt"
    path.write_text(line + "\n", encoding="ascii")
    with pytest.raises(AnnotationFormatError, match=match):
        read_grasps(path)


def test_degenerate_grasps_are_skipped(tmp_path: Path) -> None:
    path = tmp_path / "g.txt"
    path.write_text("10;10;0;0;5\n10;10;0;20;5\n", encoding="ascii")
    rectangles, skipped = read_grasps(path)
    assert (len(rectangles), skipped) == (1, 1)


def test_missing_files(tmp_path: Path) -> None:
    with pytest.raises(DatasetNotFoundError):
        JacquardDataset(tmp_path / "nope")
    with pytest.raises(DatasetNotFoundError, match="no Jacquard views"):
        JacquardDataset(tmp_path)
    _write_view(tmp_path, 0, theta_deg=0.0)
    (tmp_path / OBJECT / f"0_{OBJECT}_grasps.txt").unlink()
    with pytest.raises(DatasetError, match=r"grasps\.txt"):
        JacquardDataset(tmp_path).load(f"{OBJECT}/0")


@pytest.mark.real_data
def test_real_jacquard_views(jacquard_dir: Path) -> None:
    dataset = JacquardDataset(jacquard_dir)
    assert len(dataset) == 3
    for sample in dataset:
        assert sample.frame.shape == (1024, 1024)
        assert sample.mask is not None and sample.mask.any()
        assert len(sample.positives) > 30
        depth = sample.frame.depth_m
        assert 1.0 < np.nanmin(depth) < np.nanmax(depth) < 2.0
        # The convention, on real labels: closing axes run along the object's minor axis (from the mask's second
        # moments). With -theta (the other reading) they are tens of degrees off it.
        minor_axis = _minor_axis_angle(sample.mask)
        offsets = np.degrees([angle_difference(r.angle, minor_axis) for r in sample.positives])
        offsets_flipped = np.degrees([angle_difference(-r.angle, minor_axis) for r in sample.positives])
        assert np.median(offsets) < 10.0 < 20.0 < np.median(offsets_flipped), (offsets, offsets_flipped)
