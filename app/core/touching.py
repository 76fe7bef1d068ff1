"""Touching objects told apart by their depth: a foreground blob split where the depth jumps.

Objects that touch, or stand a few millimetres apart, are one connected blob to :mod:`app.core.foreground` (its
masks are found every second pixel and opened), so a table of three touching objects is one "object": its
centroid lies between them, its outline is theirs together, and the neighbour check of
:mod:`app.core.grasp_checks` never acts, since there is no neighbour. Seen from above, two objects meet along a
**depth jump**: a taller object's top edge over a lower neighbour, or the gap between two of one height, where the
depth falls towards the table. Within one object the depth changes smoothly from pixel to pixel (a side seen
obliquely changes it by a few pixel footprints a pixel, far less than a jump).

:func:`separate_touching` splits each object of a :class:`~app.core.foreground.Foreground`:

1. within the object's pixels, a pixel is on a **jump** when its depth differs from a 4-neighbour's by more than
   ``jump_fraction`` × its depth (6 mm at 1 m: ~3 pixel footprints of a Kinect-like camera), or has no depth; and,
   with intrinsics, on a **concave crease** (:func:`concave_creases`): where one object's side meets a
   neighbour's top at the same depth there is no jump, but the surface folds towards the camera, which no single
   convex object does;
2. the rest (the blob eroded by :data:`EDGE_ERODE_PX`, so that a rim of table around the objects joins nothing)
   falls into 4-connected **pieces**; those of at least ``min_share`` of the largest piece and
   ``min_area_px`` are objects of their own, and every other pixel of the object goes to the nearest of them
   (``cv2.distanceTransformWithLabels``), so the pieces cover the object exactly;
3. the pieces are numbered as objects are: the primary object's pieces first, largest first, then the others'.

It is a request option (``separate_touching``), off by default: a single object with a large step of its own (a
shoe's heel, a stapler's arm over its base) would also be split, and the models' figures are measured without it.
The defaults were chosen on ten cluttered tables of the simulator's tuning seeds, against its body-id render
(``studies/touching_probe.py``; its output ``reports/studies/clutter_retry/touching_probe.txt``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from app.core.foreground import MIN_AREA_PX, Foreground
from app.core.rgbd import RGBDFrame

#: Pixels the blob is eroded by before it is cut into pieces (see :func:`_pieces`).
EDGE_ERODE_PX = 2
#: Pixels around a blob's box that its edges are found on as well.
BOX_MARGIN_PX = 4


@dataclass(frozen=True)
class TouchingConfig:
    """A jump is a depth difference between 4-neighbours of more than ``jump_fraction`` × the depth (metres per
    metre); a piece is an object when it has at least ``min_area_px`` pixels (at 640 × 480; scaled with the frame's
    area) and ``min_share`` of its blob's largest piece."""

    jump_fraction: float = 0.006
    crease_deg: float = 50.0
    min_area_px: float = MIN_AREA_PX
    min_share: float = 0.1

    def __post_init__(self) -> None:
        if not (
            0 < self.jump_fraction < 1
            and 0 < self.crease_deg < 180
            and self.min_area_px > 0
            and 0 < self.min_share <= 1
        ):
            raise ValueError(
                f"need 0 < jump_fraction < 1, 0 < crease_deg < 180, min_area_px > 0 and 0 < min_share <= 1, got {self}"
            )


def jumps(depth_m: NDArray[np.floating], jump_fraction: float, stand_out: float = 2.5) -> NDArray[np.bool_]:
    """(H, W) whether each pixel lies on a depth **jump** (or has no depth): its depth differs from a 4-neighbour's
    by more than ``jump_fraction`` × the nearer of the two, and by more than ``stand_out`` times the step next to it
    on one side or the other. A surface seen obliquely (a box's side) steps by about as much from every pixel to
    the next, and by more than the fraction where it is steep, or where the depth is quantised (a 16-bit PNG in
    millimetres); a jump stands out against the steps beside it."""
    z = np.asarray(depth_m, dtype=np.float64)
    edge = ~np.isfinite(z)
    # (A step of absurd depths, 1e300 m, overflows to inf against its neighbours: a jump all the same.)
    with np.errstate(invalid="ignore", over="ignore"):
        for axis in (0, 1):
            moved = np.moveaxis(z, axis, 0)
            step = np.abs(np.diff(moved, axis=0))  # (n - 1, m): between pixel i and i + 1
            before = np.full(step.shape, np.inf)
            after = np.full(step.shape, np.inf)
            before[1:] = step[:-1]
            after[:-1] = step[1:]
            beside = np.fmin(np.nan_to_num(before, nan=np.inf), np.nan_to_num(after, nan=np.inf))
            near = np.fmin(moved[:-1], moved[1:])
            jump = (step > jump_fraction * near) & (step > stand_out * np.where(np.isinf(beside), 0.0, beside))
            marked = np.moveaxis(edge, axis, 0)
            marked[:-1] |= jump
            marked[1:] |= jump
    return edge


def _dot(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """The dot products of the 3-vectors along ``a``'s and ``b``'s last axis, summed in ``np.sum``'s order (x, then
    y, then z) by hand: the reduction over an axis of three is several times slower than three products."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def concave_creases(points: NDArray[np.float64], crease_deg: float, span_px: int = 2) -> NDArray[np.bool_]:
    """(H, W) whether each pixel lies on a **concave** crease: its surface normal and a 4-neighbour's (normals from
    the points ``span_px`` either side, facing the camera) differ by more than ``crease_deg`` and the surface folds
    towards the camera between them, ``(n_p − n_q) · (p − q) < 0``, as where one object's side meets a neighbour's
    top. A convex fold (a box's own top edge) is not a crease: the normals part the other way."""
    k = span_px
    dx = np.full(points.shape, np.nan)
    dy = np.full(points.shape, np.nan)
    dx[:, k:-k] = points[:, 2 * k :] - points[:, : -2 * k]
    dy[k:-k, :] = points[2 * k :, :] - points[: -2 * k, :]
    normals = np.empty(points.shape)  # dx × dy, as np.cross computes it, component by component
    normals[..., 0] = dx[..., 1] * dy[..., 2] - dx[..., 2] * dy[..., 1]
    normals[..., 1] = dx[..., 2] * dy[..., 0] - dx[..., 0] * dy[..., 2]
    normals[..., 2] = dx[..., 0] * dy[..., 1] - dx[..., 1] * dy[..., 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        normals /= np.sqrt(_dot(normals, normals))[..., None]
        normals *= -np.sign(_dot(normals, points))[..., None]  # towards the camera (n · p < 0)
    limit = np.cos(np.radians(crease_deg))
    crease = np.zeros(points.shape[:2], dtype=bool)
    with np.errstate(invalid="ignore"):
        for axis in (0, 1):
            head = [slice(None)] * 2
            tail = [slice(None)] * 2
            head[axis], tail[axis] = slice(None, -1), slice(1, None)
            n_p, n_q = normals[tuple(head)], normals[tuple(tail)]
            p, q = points[tuple(head)], points[tuple(tail)]
            folded = (_dot(n_p, n_q) < limit) & (_dot(n_p - n_q, p - q) < 0)
            crease[tuple(head)] |= folded
            crease[tuple(tail)] |= folded
    return crease


def _pieces(blob: NDArray[np.bool_], edge: NDArray[np.bool_], min_area_px: float, min_share: float) -> list:
    """The blob's pieces (each an (H, W) bool over the blob's box), largest first; one piece (the blob) when the
    jumps part no two that count."""
    # The blob eroded by EDGE_ERODE_PX first: a mask found every second pixel and scaled up holds a rim of the
    # table around the objects, which would join their pieces around the jumps.
    inner = cv2.erode(blob.view(np.uint8), np.ones((2 * EDGE_ERODE_PX + 1,) * 2, np.uint8)).view(bool)
    count, labels, stats, _ = cv2.connectedComponentsWithStats((inner & ~edge).view(np.uint8), connectivity=4)
    areas = stats[1:, cv2.CC_STAT_AREA]
    if count <= 2:
        return [blob]
    largest = float(areas.max())
    seeds = [1 + i for i in np.argsort(-areas, kind="stable") if areas[i] >= max(min_area_px, min_share * largest)]
    if len(seeds) < 2:
        return [blob]
    marked = np.zeros(blob.shape, np.int32)
    for number, component in enumerate(seeds, start=1):
        marked[labels == component] = number
    # Every other pixel of the blob to the nearest seed piece: the distance transform labels each pixel with the
    # zero pixel nearest to it (DIST_LABEL_PIXEL numbers the zeros in scan order), mapped back to its piece.
    source = np.where(marked > 0, 0, 255).astype(np.uint8)
    _, nearest = cv2.distanceTransformWithLabels(source, cv2.DIST_L2, 3, labelType=cv2.DIST_LABEL_PIXEL)
    lookup = np.concatenate([[0], marked.ravel()[source.ravel() == 0]])
    assigned = lookup[nearest]
    return [blob & (assigned == number) for number in range(1, len(seeds) + 1)]


def separate_touching(foreground: Foreground, frame: RGBDFrame, config: TouchingConfig | None = None) -> Foreground:
    """``foreground`` (of ``frame``) with each object split where its depth jumps or, with intrinsics, folds
    concavely (see the module docstring); the same object when nothing splits, when the frame has no depth, or when
    it has no labelled objects (a user's mask or ROI)."""
    depth_m = frame.depth_m
    if foreground.labels is None or depth_m is None:
        return foreground
    config = config or TouchingConfig()
    h, w = foreground.mask.shape
    min_area = config.min_area_px * (h * w) / (640 * 480)
    pieces: list[tuple[int, int, int, int, NDArray[np.bool_]]] = []  # (x0, y0, x1, y1, piece over that box)
    split = False
    for label in range(1, foreground.n_objects + 1):
        blob = foreground.object_mask(label)
        x, y, width, height = cv2.boundingRect(blob.view(np.uint8))
        if width == 0:
            continue
        # The blob's box with a margin, so that the jumps and creases on its rim are seen as in the whole frame.
        x, y = max(0, x - BOX_MARGIN_PX), max(0, y - BOX_MARGIN_PX)
        width, height = min(w - x, width + 2 * BOX_MARGIN_PX), min(h - y, height + 2 * BOX_MARGIN_PX)
        box = (slice(y, y + height), slice(x, x + width))
        edge = jumps(depth_m[box], config.jump_fraction)
        if frame.intrinsics is not None:
            cloud = frame.point_cloud_window(x, y, x + width, y + height).astype(np.float64)
            edge |= concave_creases(cloud, config.crease_deg)
        found = _pieces(blob[box], edge, min_area, config.min_share)
        split |= len(found) > 1
        pieces += [(x, y, x + width, y + height, piece) for piece in found]
    if not split:
        return foreground
    labels = np.zeros((h, w), np.int32)
    for number, (x0, y0, x1, y1, piece) in enumerate(pieces, start=1):
        labels[y0:y1, x0:x1][piece] = number
    return foreground.relabelled(labels)
