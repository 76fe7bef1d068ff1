"""Reader for the Cornell Grasping Dataset (Jiang, Moseson & Saxena 2011).

Per sample ``pcdXXXX`` (flat in one folder, or nested in ``01/``, ``02/`` … as the dataset ships):

* ``pcdXXXXr.png`` — RGB 640×480.
* ``pcdXXXXd.tiff`` — float32 Euclidean range in metres (the GG-CNN preprocessing), *or* the original
  ``pcdXXXX.txt`` point cloud (PCD v0.7 ASCII, mm; see :mod:`app.datasets.pcd`). The TIFF wins when both exist.
* ``pcdXXXXcpos.txt`` / ``pcdXXXXcneg.txt`` — rectangles, four ``x y`` lines each (CRLF tolerated); rectangles
  with NaN vertices are skipped, counted and logged.

Depth. Cornell's ranges are measured from the robot base, not the camera; like GG-CNN-style work we treat them as a
camera range image of a Kinect v1 (the ``kinect_v1`` preset), which gives an approximate, slightly sheared cloud —
good for local normals and curvature, not for metric poses. Ranges below ``MIN_PLAUSIBLE_RANGE_M`` (an inpainting
artefact in column 0) are marked missing.

Object ids come from ``processedData/z.txt`` (lines ``<image number> <object id> [name…]``) when present, else from
an ``objects.csv`` (``sample,object``) beside the images.

Frames of another camera in Cornell's layout (the simulated Baxter's trials, ``clients/baxter_sim/collect.py``)
describe it in a ``dataset.json`` at the root (:func:`read_description`): the dataset's name (what evaluation
reports per dataset), the camera's intrinsics and whether ``d.tiff`` holds range or camera z.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from app.core.decode import decode_depth, decode_rgb
from app.core.rectangles import GraspRectangle
from app.core.rgbd import CameraIntrinsics, RGBDFrame, range_to_depth
from app.datasets.pcd import read_pcd
from app.datasets.sample import GraspSample
from app.errors import AnnotationFormatError, DatasetError, DatasetNotFoundError, InvalidRectangleError

logger = logging.getLogger(__name__)

#: The camera the Cornell images were taken with, as a named preset (the dataset ships no intrinsics).
CORNELL_CAMERA_PRESET = "kinect_v1"
MIN_PLAUSIBLE_RANGE_M = 0.3
SAMPLE_RE = re.compile(r"^pcd(\d{4,8})r\.png$")
DESCRIPTION_FILE = "dataset.json"
NAME_RE = re.compile(r"^[a-z][a-z0-9_-]{0,39}$")
DEPTH_KINDS = ("range", "z")
BACKGROUND_RE = re.compile(r"^pcdb(\d{4,8})r\.png$")
#: Per-frame cameras of a folder whose frames were taken with different ones (a synthetic engine's).
INTRINSICS_FILE = "intrinsics.csv"


def read_rectangles(path: Path) -> tuple[list[GraspRectangle], int]:
    """Parse a ``cpos``/``cneg`` file → (valid rectangles, number skipped for NaN or degenerate vertices)."""
    rows: list[tuple[float, float]] = []
    for number, line in enumerate(Path(path).read_text(encoding="ascii").splitlines(), start=1):
        tokens = line.split()
        if not tokens:
            continue
        if len(tokens) != 2:
            raise AnnotationFormatError(f"{path}:{number}: expected 'x y', got {line.strip()!r}")
        try:
            rows.append((float(tokens[0]), float(tokens[1])))
        except ValueError:
            raise AnnotationFormatError(f"{path}:{number}: not two numbers: {line.strip()!r}") from None
    if len(rows) % 4:
        raise AnnotationFormatError(f"{path}: {len(rows)} vertex lines is not a multiple of 4")
    rectangles: list[GraspRectangle] = []
    skipped = 0
    for k, corners in enumerate(np.asarray(rows, dtype=np.float64).reshape(-1, 4, 2)):
        try:
            rectangles.append(GraspRectangle.from_cornell(corners))
        except InvalidRectangleError as exc:
            skipped += 1
            logger.warning("%s: skipping rectangle %d: %s", path, k, exc)
    return rectangles, skipped


def write_rectangles(path: Path, rectangles: list[GraspRectangle]) -> None:
    """Write rectangles in Cornell's format (four ``x y`` lines each, CRLF line endings)."""
    lines = [f"{x:.3f} {y:.3f}" for r in rectangles for x, y in r.corners()]
    Path(path).write_bytes("".join(f"{line}\r\n" for line in lines).encode("ascii"))


@dataclass(frozen=True)
class FolderDescription:
    """What a ``dataset.json`` says of a folder in Cornell's layout: ``name`` (e.g. ``"baxter-sim"``; Cornell's own
    folders have none and are ``"cornell"``), ``intrinsics`` (``None``: Cornell's Kinect) and ``depth_kind``
    (``"range"`` along each ray, as Cornell's TIFFs, or ``"z"``), ``trial_labels`` (a robot's trials, not a
    labeller's rectangles)."""

    name: str = "cornell"
    intrinsics: CameraIntrinsics | None = None
    depth_kind: str = "range"
    trial_labels: bool = False
    synthetic: bool = False


def read_description(root: Path) -> FolderDescription:
    """The folder's ``dataset.json``, checked (:class:`AnnotationFormatError` names the file and the field), or
    Cornell's defaults when there is none. Keys: ``name`` (lower case, digits, ``-``/``_``, at most 40),
    ``intrinsics`` (``{"fx", "fy", "cx", "cy"}`` in pixels), ``depth_kind`` (``"range"`` or ``"z"``),
    ``trial_labels`` (``true``: the rectangles are a robot's trials labelled by outcome, see
    :class:`GraspSample`), ``synthetic`` (``true``: rendered and labelled by a synthetic data engine); others are
    kept for people (provenance) and ignored here."""
    path = Path(root) / DESCRIPTION_FILE
    if not path.is_file():
        return FolderDescription()
    try:
        body = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as error:  # RecursionError: nested too deep
        raise AnnotationFormatError(f"{path}: not JSON: {type(error).__name__}: {error}") from None
    if not isinstance(body, dict):
        raise AnnotationFormatError(f"{path}: expected a JSON object, got {type(body).__name__}")
    name = body.get("name", "cornell")
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise AnnotationFormatError(f"{path}: 'name' must match {NAME_RE.pattern}, got {name!r}")
    depth_kind = body.get("depth_kind", "range")
    if depth_kind not in DEPTH_KINDS:
        raise AnnotationFormatError(f"{path}: 'depth_kind' must be one of {DEPTH_KINDS}, got {depth_kind!r}")
    flags = {}
    for key in ("trial_labels", "synthetic"):
        flags[key] = body.get(key, False)
        if not isinstance(flags[key], bool):
            raise AnnotationFormatError(f"{path}: {key!r} must be true or false, got {flags[key]!r}")
    intrinsics = None
    if "intrinsics" in body:
        given = body["intrinsics"]
        keys = ("fx", "fy", "cx", "cy")
        if not isinstance(given, dict) or set(given) != set(keys):
            raise AnnotationFormatError(f"{path}: 'intrinsics' must be an object with exactly {', '.join(keys)}")
        values = [given[key] for key in keys]
        if not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in values):
            raise AnnotationFormatError(f"{path}: 'intrinsics' values must be finite numbers, got {values}")
        try:
            intrinsics = CameraIntrinsics(*(float(v) for v in values))
        except ValueError as error:
            raise AnnotationFormatError(f"{path}: {error}") from None
    return FolderDescription(name=name, intrinsics=intrinsics, depth_kind=depth_kind, **flags)


def read_frame_intrinsics(root: Path) -> dict[str, CameraIntrinsics]:
    """The folder's ``intrinsics.csv`` (columns ``sample,fx,fy,cx,cy``, pixels): each frame's own camera, where the
    frames were taken with different ones; ``{}`` without the file. :class:`AnnotationFormatError` names the file
    and line of a malformed row."""
    path = Path(root) / INTRINSICS_FILE
    if not path.is_file():
        return {}
    cameras: dict[str, CameraIntrinsics] = {}
    with path.open(newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        if reader.fieldnames is None or not {"sample", "fx", "fy", "cx", "cy"} <= set(reader.fieldnames):
            raise AnnotationFormatError(f"{path}: needs the columns 'sample,fx,fy,cx,cy'")
        for line, row in enumerate(reader, start=2):
            try:
                values = [float(row[key]) for key in ("fx", "fy", "cx", "cy")]
                cameras[row["sample"].strip()] = CameraIntrinsics(*values)
            except (TypeError, ValueError) as error:
                raise AnnotationFormatError(f"{path}:{line}: {error}") from None
    return cameras


def _read_object_ids(root: Path) -> dict[str, str]:
    z_txt = next(
        (p for p in (root / "processedData" / "z.txt", root.parent / "processedData" / "z.txt") if p.is_file()),
        None,
    )
    if z_txt is not None:
        ids: dict[str, str] = {}
        for line in z_txt.read_text(encoding="ascii").splitlines():
            tokens = line.split()
            if len(tokens) >= 2 and tokens[0].isdigit():
                ids[f"pcd{int(tokens[0]):04d}"] = tokens[1]
        return ids
    csv_path = root / "objects.csv"
    if csv_path.is_file():
        with csv_path.open(newline="", encoding="utf-8") as handle:
            reader = csv.DictReader(handle)
            if reader.fieldnames is None or not {"sample", "object"} <= set(reader.fieldnames):
                raise AnnotationFormatError(f"{csv_path}: needs the columns 'sample,object'")
            return {row["sample"].strip(): row["object"].strip() for row in reader}
    return {}


@dataclass
class CornellDataset:
    """Lazy reader over a Cornell folder; iterate for :class:`GraspSample` objects in sample order.

    ``intrinsics``: the ``dataset.json``'s when the folder has one (:func:`read_description`), else the
    ``kinect_v1`` preset *because that is the camera Cornell was taken with*; passing them overrides both. A frame
    listed in the folder's ``intrinsics.csv`` (:func:`read_frame_intrinsics`) has its own camera, whatever these.
    """

    root: Path
    intrinsics: CameraIntrinsics | None = None
    description: FolderDescription = field(init=False)
    _rgb_paths: dict[str, Path] = field(init=False, repr=False)
    _object_ids: dict[str, str] = field(init=False, repr=False)
    _cameras: dict[str, CameraIntrinsics] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.root = Path(self.root)
        if not self.root.is_dir():
            raise DatasetNotFoundError(f"Cornell dataset folder not found: {self.root}")
        self.description = read_description(self.root)
        if self.intrinsics is None:
            self.intrinsics = self.description.intrinsics or CameraIntrinsics.preset(CORNELL_CAMERA_PRESET)
        found = {}
        for path in self.root.rglob("pcd*r.png"):
            if (match := SAMPLE_RE.match(path.name)) is not None:
                found[f"pcd{match.group(1)}"] = path
        if not found:
            raise DatasetNotFoundError(f"no Cornell samples (pcdXXXXr.png) under {self.root}")
        self._rgb_paths = dict(sorted(found.items()))
        self._object_ids = _read_object_ids(self.root)
        self._cameras = read_frame_intrinsics(self.root)

    @property
    def sample_ids(self) -> list[str]:
        """Sample names (``pcdXXXX``) in order."""
        return list(self._rgb_paths)

    def __len__(self) -> int:
        return len(self._rgb_paths)

    def __iter__(self) -> Iterator[GraspSample]:
        return (self.load(sample_id) for sample_id in self._rgb_paths)

    def object_id(self, sample_id: str) -> str | None:
        """The object an image shows, when the dataset says."""
        return self._object_ids.get(sample_id)

    def background_paths(self) -> list[Path]:
        """Images of the empty scene (``pcdbXXXXr.png``) found under the root, in order."""
        return sorted(p for p in self.root.rglob("pcdb*r.png") if BACKGROUND_RE.match(p.name))

    def load(self, sample_id: str) -> GraspSample:
        """Read one sample; raises :class:`DatasetError` subclasses for missing or malformed files."""
        try:
            rgb_path = self._rgb_paths[sample_id]
        except KeyError:
            raise DatasetNotFoundError(f"no sample {sample_id!r} under {self.root}") from None
        folder = rgb_path.parent
        rgb = decode_rgb(rgb_path.read_bytes())
        intrinsics = self._cameras.get(sample_id, self.intrinsics)
        assert intrinsics is not None  # set in __post_init__
        stored_m = self._read_range(folder, sample_id, rgb.shape[:2])  # range, or z where the description says
        stored_m[stored_m < MIN_PLAUSIBLE_RANGE_M] = np.nan
        depth_m = stored_m if self.description.depth_kind == "z" else range_to_depth(stored_m, intrinsics)
        frame = RGBDFrame(rgb=rgb, depth_m=depth_m, intrinsics=intrinsics)
        positives, skipped_pos = self._read_optional_rectangles(folder / f"{sample_id}cpos.txt", required=True)
        negatives, skipped_neg = self._read_optional_rectangles(folder / f"{sample_id}cneg.txt", required=False)
        return GraspSample(
            sample_id=sample_id,
            frame=frame,
            positives=tuple(positives),
            negatives=tuple(negatives),
            object_id=self.object_id(sample_id),
            skipped_positives=skipped_pos,
            skipped_negatives=skipped_neg,
            dataset=self.description.name,
            trial_labels=self.description.trial_labels,
            synthetic=self.description.synthetic,
        )

    def check_annotations(self) -> int:
        """Without decoding an image: every sample has its depth (TIFF or PCD) and its positives file, and every
        rectangle file parses (:class:`AnnotationFormatError` names the file and line). Returns the number of valid
        positives, for a caller checking a dataset before a job reads it all."""
        positives = 0
        for sample_id, rgb_path in self._rgb_paths.items():
            folder = rgb_path.parent
            if not ((folder / f"{sample_id}d.tiff").is_file() or (folder / f"{sample_id}.txt").is_file()):
                raise DatasetError(f"{sample_id}: neither {sample_id}d.tiff nor {sample_id}.txt in {folder}")
            positives += len(self._read_optional_rectangles(folder / f"{sample_id}cpos.txt", required=True)[0])
            self._read_optional_rectangles(folder / f"{sample_id}cneg.txt", required=False)
        return positives

    def _read_range(self, folder: Path, sample_id: str, shape: tuple[int, int]) -> NDArray[np.float32]:
        tiff = folder / f"{sample_id}d.tiff"
        if tiff.is_file():
            range_m = decode_depth(tiff.read_bytes())
        elif (pcd := folder / f"{sample_id}.txt").is_file():
            range_m = read_pcd(pcd).range_image(*shape, unit_m=0.001)
        else:
            raise DatasetError(f"{sample_id}: neither {tiff.name} nor {sample_id}.txt in {folder}")
        if range_m.shape != shape:
            raise DatasetError(f"{sample_id}: depth shape {range_m.shape} != rgb shape {shape}")
        return range_m

    @staticmethod
    def _read_optional_rectangles(path: Path, *, required: bool) -> tuple[list[GraspRectangle], int]:
        if not path.is_file():
            if required:
                raise DatasetError(f"missing rectangle file {path}")
            return [], 0
        return read_rectangles(path)
