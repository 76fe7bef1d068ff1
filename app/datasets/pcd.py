"""Point Cloud Data files (PCL's PCD v0.7, ASCII), as the full Cornell dataset ships them.

Cornell's ``pcdXXXX.txt`` holds the fields ``x y z rgb index``: coordinates in **millimetres** in the robot-base
frame, ``rgb`` a float whose bits pack 8-bit R, G, B, and ``index`` the pixel (``row = index // width_px``,
``col = index % width_px``) of a 640×480 image; pixels without a measurement are simply absent.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from app.errors import AnnotationFormatError

REQUIRED_FIELDS = ("x", "y", "z", "index")


@dataclass(frozen=True, eq=False)
class PointCloudFile:
    """The points of one PCD file: ``xyz`` (n, 3) in the file's units and ``index`` (n,) pixel indices.

    The ``rgb`` field is not read: Cornell's colour comes from ``pcdXXXXr.png``, which is aligned with ``index``.
    """

    xyz: NDArray[np.float64]
    index: NDArray[np.int64]

    def range_image(self, height_px: int, width_px: int, *, unit_m: float = 0.001) -> NDArray[np.float32]:
        """Euclidean distance of each point from the frame's origin, as an (H, W) image in metres; NaN = none."""
        if (self.index < 0).any() or (self.index >= height_px * width_px).any():
            raise AnnotationFormatError(f"PCD point index outside a {width_px}x{height_px} image")
        image = np.full(height_px * width_px, np.nan, dtype=np.float32)
        image[self.index] = np.linalg.norm(self.xyz, axis=1) * unit_m
        return image.reshape(height_px, width_px)


def _parse_header(lines: list[str], path: Path) -> tuple[dict[str, str], int]:
    header: dict[str, str] = {}
    for number, line in enumerate(lines):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        key, _, value = stripped.partition(" ")
        header[key.upper()] = value.strip()
        if key.upper() == "DATA":
            return header, number + 1
    raise AnnotationFormatError(f"{path}: PCD header has no DATA line")


def read_pcd(path: Path) -> PointCloudFile:
    """Read an ASCII PCD file with at least the fields ``x y z index`` (``rgb`` optional)."""
    text = Path(path).read_text(encoding="ascii", errors="strict")
    lines = text.splitlines()
    header, data_start = _parse_header(lines[:64], path)
    if header.get("DATA", "").lower() != "ascii":
        raise AnnotationFormatError(f"{path}: only ASCII PCD files are supported, got DATA {header.get('DATA')!r}")
    fields = header.get("FIELDS", "").split()
    missing = [f for f in REQUIRED_FIELDS if f not in fields]
    if missing:
        raise AnnotationFormatError(f"{path}: PCD lacks fields {missing} (has {fields})")
    body = "\n".join(lines[data_start:])
    try:
        table = np.loadtxt(io.StringIO(body), dtype=np.float64, ndmin=2)
    except ValueError as exc:
        raise AnnotationFormatError(f"{path}: malformed PCD data: {exc}") from exc
    if table.shape[0] and table.shape[1] != len(fields):
        raise AnnotationFormatError(f"{path}: PCD rows have {table.shape[1]} values for {len(fields)} fields")
    declared = int(header.get("POINTS", table.shape[0]))
    if declared != table.shape[0]:
        raise AnnotationFormatError(f"{path}: header declares {declared} points, found {table.shape[0]}")
    col = {name: i for i, name in enumerate(fields)}
    xyz = table[:, [col["x"], col["y"], col["z"]]] if table.size else np.empty((0, 3))
    index = table[:, col["index"]].astype(np.int64) if table.size else np.empty(0, dtype=np.int64)
    return PointCloudFile(xyz=xyz, index=index)


def write_pcd(path: Path, xyz: NDArray[np.floating], index: NDArray[np.integer], rgb: NDArray[np.uint8]) -> None:
    """Write an ASCII PCD v0.7 file with fields ``x y z rgb index`` (Cornell's layout; PCL's packed rgb float)."""
    packed = (
        (rgb[:, 0].astype(np.uint32) << 16) | (rgb[:, 1].astype(np.uint32) << 8) | rgb[:, 2].astype(np.uint32)
    ).view(np.float32)
    n = len(xyz)
    header = (
        "# .PCD v.7 - Point Cloud Data file format\n"
        "VERSION .7\nFIELDS x y z rgb index\nSIZE 4 4 4 4 4\nTYPE F F F F U\nCOUNT 1 1 1 1 1\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA ascii\n"
    )
    with Path(path).open("w", encoding="ascii") as handle:
        handle.write(header)
        for (x, y, z), c, i in zip(xyz, packed, index, strict=True):
            handle.write(f"{x:.4f} {y:.4f} {z:.4f} {c:.9e} {int(i)}\n")
