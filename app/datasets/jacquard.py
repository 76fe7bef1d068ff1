"""Reader for the Jacquard dataset (Depierre, Dellandréa & Chen 2018).

One folder per object (its ShapeNet id), and per view ``<view>_<id>_``:

* ``RGB.png`` (1024×1024), ``perfect_depth.tiff`` (float32 metres, LZW-compressed — read with imagecodecs),
  optional ``stereo_depth.tiff`` (holes are -1), optional ``mask.png`` (non-zero = object);
* ``grasps.txt``: lines ``x;y;theta_deg;opening;jaw`` in pixels and degrees; all are positives (Jacquard has no
  negative labels). For the angle convention see :meth:`GraspRectangle.from_jacquard`.

Jacquard publishes no camera intrinsics, so frames have ``intrinsics=None`` unless the caller supplies a model.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from app.core.decode import decode_depth, decode_mask, decode_rgb
from app.core.rectangles import GraspRectangle
from app.core.rgbd import CameraIntrinsics, RGBDFrame
from app.datasets.sample import GraspSample
from app.errors import AnnotationFormatError, DatasetError, DatasetNotFoundError, InvalidRectangleError

VIEW_RE = re.compile(r"^(\d+)_(.+)_RGB\.png$")


def read_grasps(path: Path) -> tuple[list[GraspRectangle], int]:
    """Parse a Jacquard ``grasps.txt`` → (rectangles, number skipped as degenerate)."""
    rectangles: list[GraspRectangle] = []
    skipped = 0
    for number, line in enumerate(Path(path).read_text(encoding="ascii").splitlines(), start=1):
        if not line.strip():
            continue
        parts = line.strip().split(";")
        if len(parts) != 5:
            raise AnnotationFormatError(f"{path}:{number}: expected 'x;y;theta;opening;jaw', got {line!r}")
        try:
            x, y, theta_deg, opening, jaw = (float(p) for p in parts)
        except ValueError:
            raise AnnotationFormatError(f"{path}:{number}: not five numbers: {line!r}") from None
        try:
            rectangles.append(GraspRectangle.from_jacquard(x, y, theta_deg, opening, jaw))
        except InvalidRectangleError:
            skipped += 1
    return rectangles, skipped


@dataclass
class JacquardDataset:
    """Lazy reader over a Jacquard folder; iterate for :class:`GraspSample` objects.

    ``depth`` picks the rendered (``"perfect"``) or the simulated stereo (``"stereo"``) depth.
    """

    root: Path
    depth: Literal["perfect", "stereo"] = "perfect"
    intrinsics: CameraIntrinsics | None = None
    _views: dict[str, tuple[Path, str]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.root = Path(self.root)
        if not self.root.is_dir():
            raise DatasetNotFoundError(f"Jacquard dataset folder not found: {self.root}")
        if self.depth not in ("perfect", "stereo"):
            raise ValueError(f"depth must be 'perfect' or 'stereo', got {self.depth!r}")
        views = {}
        for path in self.root.rglob("*_RGB.png"):
            if (match := VIEW_RE.match(path.name)) is not None:
                prefix = path.name[: -len("RGB.png")]
                views[f"{match.group(2)}/{match.group(1)}"] = (path.parent / prefix, match.group(2))
        if not views:
            raise DatasetNotFoundError(f"no Jacquard views (*_RGB.png) under {self.root}")
        self._views = dict(sorted(views.items()))

    @property
    def sample_ids(self) -> list[str]:
        """View names ``<object id>/<view>`` in order."""
        return list(self._views)

    def __len__(self) -> int:
        return len(self._views)

    def __iter__(self) -> Iterator[GraspSample]:
        return (self.load(sample_id) for sample_id in self._views)

    def object_id(self, sample_id: str) -> str | None:
        """The object a view shows (the folder its files are in)."""
        view = self._views.get(sample_id)
        return None if view is None else view[1]

    def check_annotations(self) -> int:
        """Without decoding an image: every view has its depth and grasps files, and every grasps file parses
        (:class:`AnnotationFormatError` names the file and line). Returns the number of valid positives."""
        positives = 0
        for sample_id in self._views:
            _, grasp_path = self._required_paths(sample_id)
            positives += len(read_grasps(grasp_path)[0])
        return positives

    def _required_paths(self, sample_id: str) -> tuple[Path, Path]:
        """The view's depth and grasps files; :class:`DatasetError` when one is missing."""
        try:
            prefix, _ = self._views[sample_id]
        except KeyError:
            raise DatasetNotFoundError(f"no Jacquard view {sample_id!r} under {self.root}") from None
        depth_path = prefix.with_name(f"{prefix.name}{self.depth}_depth.tiff")
        grasp_path = prefix.with_name(f"{prefix.name}grasps.txt")
        for required in (depth_path, grasp_path):
            if not required.is_file():
                raise DatasetError(f"{sample_id}: missing {required.name}")
        return depth_path, grasp_path

    def load(self, sample_id: str) -> GraspSample:
        """Read one view."""
        depth_path, grasp_path = self._required_paths(sample_id)
        prefix, object_id = self._views[sample_id]
        mask_path = prefix.with_name(f"{prefix.name}mask.png")
        frame = RGBDFrame(
            rgb=decode_rgb(prefix.with_name(f"{prefix.name}RGB.png").read_bytes()),
            depth_m=decode_depth(depth_path.read_bytes()),
            intrinsics=self.intrinsics,
        )
        positives, skipped = read_grasps(grasp_path)
        return GraspSample(
            sample_id=sample_id,
            frame=frame,
            positives=tuple(positives),
            object_id=object_id,
            mask=decode_mask(mask_path.read_bytes()) if mask_path.is_file() else None,
            skipped_positives=skipped,
            dataset="jacquard",
        )
