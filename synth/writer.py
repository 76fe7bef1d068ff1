"""A dataset folder in Cornell's layout, as ``app/datasets/cornell.py`` reads it.

Per frame, sample id ``pcd`` + the frame's number (``first_number`` + its index) in at least six digits:

* ``pcdNNNNNNr.png`` — the colour image, 8-bit RGB;
* ``pcdNNNNNNd.tiff`` — float32 **camera z** in metres, NaN where the sensor model measured nothing
  (zlib-compressed);
* ``pcdNNNNNNcpos.txt`` / ``pcdNNNNNNcneg.txt`` — positive / negative rectangles, four ``x y`` lines each (pixels,
  three decimals, CRLF as Cornell's), in ``corners()`` order: v0→v1 along the closing axis, v1→v2 along the jaw;
* ``pcdNNNNNNscene.json`` — what made the frame (camera pose and preset, objects, poses, label counts; for people).

Per folder, written when the run ends: ``objects.csv`` (``sample,object``: the id of each frame's largest object,
:mod:`synth.library`), ``intrinsics.csv`` (``sample,fx,fy,cx,cy``: each frame's own camera, pixels) and
``dataset.json`` (``name``, ``"depth_kind": "z"``, ``"synthetic": true`` and ``provenance``: the seed, counts,
settings, gripper, object sources and library versions). A ``dataset.json`` with ``"complete": false`` in its
provenance is written first, so a folder cut short is still read as camera z and known to be incomplete.

Every file's bytes depend only on the frame (no times, hosts or worker counts), so a run split any way over
processes writes the same folder; each file is written to a temporary name and renamed into place.
"""

from __future__ import annotations

import io
import json
import os
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import tifffile

from synth.frame import FrameResult
from synth.labels import corners

DESCRIPTION = "dataset.json"
NAME_RE = re.compile(r"^[a-z][a-z0-9_-]{0,39}$")
#: The largest frame number the reader's pattern (``pcd\d{4,8}``) accepts.
MAX_NUMBER = 99_999_999
SAMPLE_FILE_RE = re.compile(r"^pcd\d{6,8}(r\.png|d\.tiff|cpos\.txt|cneg\.txt|scene\.json)$")
FOLDER_FILES = ("objects.csv", "intrinsics.csv", DESCRIPTION)


def sample_id(number: int) -> str:
    if not 0 <= number <= MAX_NUMBER:
        raise ValueError(f"frame number {number} outside [0, {MAX_NUMBER}]")
    return f"pcd{number:06d}"


@dataclass(frozen=True)
class FrameFiles:
    """A frame encoded: ``files`` (name → bytes) and the rows it adds to the folder's tables."""

    index: int
    sample: str
    files: dict[str, bytes]
    object_id: str
    intrinsics: tuple[float, float, float, float]
    positives: int
    negatives: int


def rectangle_text(params: np.ndarray) -> bytes:
    lines = [f"{x:.3f} {y:.3f}\r\n" for rect in corners(params) for x, y in rect]
    return "".join(lines).encode("ascii")


def encode_frame(result: FrameResult, first_number: int) -> FrameFiles:
    """The frame's files (see the module docstring)."""
    sample = sample_id(first_number + result.index)
    ok, png = cv2.imencode(".png", np.ascontiguousarray(result.rgb[:, :, ::-1]))
    if not ok:
        raise RuntimeError(f"{sample}: PNG encoding failed")
    tiff = io.BytesIO()
    tifffile.imwrite(tiff, result.depth_z.astype(np.float32), compression="zlib", compressionargs={"level": 1},
                     metadata=None)  # fmt: skip
    meta = {"sample": sample, "index": result.index, "object": result.object_id, **result.meta}
    files = {
        f"{sample}r.png": png.tobytes(),
        f"{sample}d.tiff": tiff.getvalue(),
        f"{sample}cpos.txt": rectangle_text(result.positives),
        f"{sample}cneg.txt": rectangle_text(result.negatives),
        f"{sample}scene.json": (json.dumps(meta, indent=1) + "\n").encode("utf-8"),
    }
    return FrameFiles(
        result.index, sample, files, result.object_id, result.camera.intrinsics,
        len(result.positives), len(result.negatives),
    )  # fmt: skip


def _write_atomic(path: Path, data: bytes) -> None:
    temporary = path.with_name(f".{path.name}.tmp")
    temporary.write_bytes(data)
    os.replace(temporary, path)


class DatasetWriter:
    """Writes one run's folder: ``prepare`` (the folder must be new or empty, or a former synthetic dataset with
    ``overwrite``), ``write`` per frame in any order, ``finish`` the folder's tables."""

    def __init__(self, root: Path, name: str, *, overwrite: bool = False) -> None:
        if not NAME_RE.match(name):
            raise ValueError(f"dataset name must match {NAME_RE.pattern} (lower case, at most 40), got {name!r}")
        self.root, self.name = Path(root), name
        self.rows: dict[str, FrameFiles] = {}
        self._prepare(overwrite)

    def _prepare(self, overwrite: bool) -> None:
        root = self.root
        if root.exists() and not root.is_dir():
            raise ValueError(f"--out {root} exists and is not a folder")
        present = sorted(p.name for p in root.iterdir()) if root.is_dir() else []
        if present:
            ours = all(SAMPLE_FILE_RE.match(n) or n in FOLDER_FILES for n in present)
            synthetic = False
            if (root / DESCRIPTION).is_file():
                try:
                    synthetic = json.loads((root / DESCRIPTION).read_text(encoding="utf-8")).get("synthetic") is True
                except (json.JSONDecodeError, UnicodeDecodeError, AttributeError):
                    synthetic = False
            if not (overwrite and ours and synthetic):
                raise ValueError(
                    f"--out {root} is not empty ({len(present)} entries); give a new folder, or --overwrite to "
                    "replace a synthetic dataset this engine wrote there (nothing else in it)"
                )
            for entry in present:
                (root / entry).unlink()
        root.mkdir(parents=True, exist_ok=True)

    def start(self, description: dict[str, Any]) -> None:
        self._description(description, complete=False)

    def write(self, frame: FrameFiles) -> None:
        for name, data in frame.files.items():
            _write_atomic(self.root / name, data)
        # Its table rows only: kept with its files, every frame written stayed in memory (5,000 frames: 6.1 GB).
        self.rows[frame.sample] = replace(frame, files={})

    def _description(self, provenance: dict[str, Any], *, complete: bool) -> None:
        body = {
            "name": self.name,
            "depth_kind": "z",
            "synthetic": True,
            "provenance": {"complete": complete, **provenance},
        }
        _write_atomic(self.root / DESCRIPTION, (json.dumps(body, indent=2) + "\n").encode("utf-8"))

    def finish(self, provenance: dict[str, Any]) -> dict[str, int]:
        """The folder's tables and final ``dataset.json``; returns the counts it records."""
        rows = [self.rows[s] for s in sorted(self.rows)]
        objects = "sample,object\n" + "".join(f"{r.sample},{r.object_id}\n" for r in rows)
        intrinsics = "sample,fx,fy,cx,cy\n" + "".join(
            f"{r.sample},{r.intrinsics[0]:.3f},{r.intrinsics[1]:.3f},{r.intrinsics[2]:.3f},{r.intrinsics[3]:.3f}\n"
            for r in rows
        )
        _write_atomic(self.root / "objects.csv", objects.encode("utf-8"))
        _write_atomic(self.root / "intrinsics.csv", intrinsics.encode("utf-8"))
        counts = {
            "frames": len(rows),
            "positives": sum(r.positives for r in rows),
            "negatives": sum(r.negatives for r in rows),
            "frames_without_positives": sum(r.positives == 0 for r in rows),
            "objects": len({r.object_id for r in rows}),
        }
        self._description({**provenance, "counts": counts}, complete=True)
        return counts
