"""Open a dataset folder of either supported kind."""

from __future__ import annotations

from pathlib import Path

from app.datasets.cornell import CornellDataset
from app.datasets.jacquard import JacquardDataset
from app.errors import DatasetNotFoundError


def open_dataset(path: Path, kind: str = "auto") -> CornellDataset | JacquardDataset:
    """Open ``path`` as a Cornell or Jacquard folder; ``auto`` picks Jacquard when ``*_grasps.txt`` files exist."""
    if kind == "auto":
        if not path.is_dir():
            raise DatasetNotFoundError(f"dataset folder not found: {path}")
        kind = "jacquard" if next(path.rglob("*_grasps.txt"), None) is not None else "cornell"
    if kind == "cornell":
        return CornellDataset(path)
    if kind == "jacquard":
        return JacquardDataset(path)
    raise ValueError(f"unknown dataset kind {kind!r}")
