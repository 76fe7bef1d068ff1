from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.datasets.pcd import read_pcd, write_pcd
from app.errors import AnnotationFormatError


def test_round_trip_and_range_image(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    index = np.sort(rng.choice(20 * 30, size=100, replace=False))
    xyz = rng.uniform(-500, 1500, size=(100, 3))
    rgb = rng.integers(0, 256, size=(100, 3), dtype=np.uint8)
    write_pcd(tmp_path / "p.txt", xyz, index, rgb)
    cloud = read_pcd(tmp_path / "p.txt")
    np.testing.assert_array_equal(cloud.index, index)
    np.testing.assert_allclose(cloud.xyz, xyz, atol=1e-4)
    image = cloud.range_image(20, 30, unit_m=0.001)
    assert np.isfinite(image).sum() == 100
    np.testing.assert_allclose(image.ravel()[index], np.linalg.norm(xyz, axis=1) / 1000, rtol=1e-6)


HEADER = "VERSION .7\nFIELDS x y z rgb index\nSIZE 4 4 4 4 4\nTYPE F F F F U\nCOUNT 1 1 1 1 1\n"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        pytest.param(HEADER + "POINTS 1\n1 2 3 0 0\n", "no DATA", id="no-data-line"),
        pytest.param(HEADER + "POINTS 1\nDATA binary\n", "only ASCII", id="binary"),
        pytest.param("FIELDS x y z\nPOINTS 1\nDATA ascii\n1 2 3\n", "lacks fields", id="no-index"),
        pytest.param(HEADER + "POINTS 2\nDATA ascii\n1 2 3 0 0\n", "declares 2", id="count-mismatch"),
        pytest.param(HEADER + "POINTS 1\nDATA ascii\n1 2 3 0\n", "values for 5 fields", id="short-row"),
        pytest.param(HEADER + "POINTS 1\nDATA ascii\n1 2 x 0 0\n", "malformed", id="text-value"),
    ],
)
def test_malformed_pcd(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "bad.txt"
    path.write_text(text, encoding="ascii")
    with pytest.raises(AnnotationFormatError, match=match):
        read_pcd(path)


def test_index_outside_the_image(tmp_path: Path) -> None:
    path = tmp_path / "p.txt"
    path.write_text(HEADER + "POINTS 1\nDATA ascii\n1 2 3 0 999\n", encoding="ascii")
    with pytest.raises(AnnotationFormatError, match="outside"):
        read_pcd(path).range_image(10, 10)
