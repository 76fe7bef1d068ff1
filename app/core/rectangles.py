"""Oriented grasp rectangles in image pixels, and their exact overlap.

Conventions (image frame: x to the right, y down, origin at the top-left pixel's centre, units pixels):

* ``x, y`` — the rectangle's centre.
* ``angle`` — direction of the gripper's **closing axis** in the image, radians, normalised to [-π/2, π/2).
  Measured from +x towards +y (so, as y points down, a positive angle turns *clockwise* on screen). A rectangle is
  symmetric under a half turn, hence the half-open range of width π.
* ``opening_px`` — length along the closing axis (the jaws' opening).
* ``jaw_px`` — length across it (the size of a gripper plate).

The Cornell files list the four vertices so that edge 0→1 is the closing axis; :meth:`GraspRectangle.corners`
returns them in the same order (v0→v1 along +angle, v1→v2 along the jaw direction).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from app.errors import InvalidRectangleError

#: Smallest side accepted, pixels: anything thinner is a degenerate label, not a grasp.
MIN_SIDE_PX = 1e-3


def normalise_angle(angle_rad: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
    """Map any angle (radians) onto [-π/2, π/2), the range of an undirected closing axis."""
    wrapped = np.mod(np.asarray(angle_rad, dtype=np.float64) + math.pi / 2, math.pi) - math.pi / 2
    # np.mod can return exactly π for inputs a hair below a multiple of π; fold that onto -π/2.
    wrapped = np.where(wrapped >= math.pi / 2, wrapped - math.pi, wrapped)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def angle_difference(a_rad: ArrayLike, b_rad: ArrayLike) -> float | NDArray[np.float64]:
    """Smallest difference between two undirected axes, radians in [0, π/2] (broadcasts)."""
    diff = np.mod(np.asarray(a_rad, dtype=np.float64) - np.asarray(b_rad, dtype=np.float64), math.pi)
    result = np.minimum(diff, math.pi - diff)
    return float(result) if np.ndim(result) == 0 else result


@dataclass(frozen=True, slots=True)
class GraspRectangle:
    """An oriented grasp rectangle (see the module docstring for axes, units and the angle range)."""

    x: float
    y: float
    angle: float
    opening_px: float
    jaw_px: float

    def __post_init__(self) -> None:
        values = (self.x, self.y, self.angle, self.opening_px, self.jaw_px)
        if not all(math.isfinite(v) for v in values):
            raise InvalidRectangleError(f"rectangle has non-finite parameters {values}")
        if self.opening_px < MIN_SIDE_PX or self.jaw_px < MIN_SIDE_PX:
            raise InvalidRectangleError(
                f"degenerate rectangle: opening_px={self.opening_px:g}, jaw_px={self.jaw_px:g} "
                f"(both must be >= {MIN_SIDE_PX:g} px)"
            )
        # Frozen dataclass: normalise through object.__setattr__ so every instance is canonical.
        object.__setattr__(self, "angle", normalise_angle(self.angle))
        for name in ("x", "y", "opening_px", "jaw_px"):
            object.__setattr__(self, name, float(getattr(self, name)))

    # -- construction ------------------------------------------------------------------------------------------
    @classmethod
    def from_cornell(cls, corners: ArrayLike) -> GraspRectangle:
        """Fit a rectangle to four Cornell vertices (4, 2) in (x, y) pixels; edge 0→1 is the closing axis.

        Cornell labels are parallelograms, not always exact rectangles (their corners can be ~2° off square),
        so the centre is the vertices' mean, the opening the mean length of edges 0→1 and 3→2, the jaw that of
        edges 1→2 and 0→3, and the angle that of the summed closing edges.
        """
        pts = np.asarray(corners, dtype=np.float64)
        if pts.shape != (4, 2):
            raise InvalidRectangleError(f"Cornell rectangle needs 4 (x, y) vertices, got shape {pts.shape}")
        if not np.isfinite(pts).all():
            raise InvalidRectangleError(f"Cornell rectangle has non-finite vertices: {pts.tolist()}")
        closing_a, closing_b = pts[1] - pts[0], pts[2] - pts[3]
        jaw_a, jaw_b = pts[2] - pts[1], pts[3] - pts[0]
        opening = 0.5 * (np.hypot(*closing_a) + np.hypot(*closing_b))
        jaw = 0.5 * (np.hypot(*jaw_a) + np.hypot(*jaw_b))
        closing = closing_a + closing_b
        if opening < MIN_SIDE_PX or jaw < MIN_SIDE_PX or np.hypot(*closing) < MIN_SIDE_PX:
            raise InvalidRectangleError(f"degenerate Cornell rectangle (zero-length edges): {pts.tolist()}")
        centre = pts.mean(axis=0)
        angle = math.atan2(closing[1], closing[0])
        return cls(float(centre[0]), float(centre[1]), angle, float(opening), float(jaw))

    @classmethod
    def from_jacquard(cls, x: float, y: float, theta_deg: float, opening_px: float, jaw_px: float) -> GraspRectangle:
        """Build from one Jacquard ``x;y;theta;opening;jaw`` line (pixels, degrees).

        Jacquard's theta is the closing axis measured in the image frame itself (from +x towards +y, y down), so
        it maps to our angle unchanged, in radians. Checked by eye on the three views in
        ``../shared/data/jacquard`` (``python -m app.datasets render``): with ``+theta`` the closing edges cross the
        phone-shaped object's short axis; with ``-theta`` (GG-CNN's reading, which also swaps x and y) they run
        about 45° off it. Pinned by ``tests/datasets/test_jacquard.py``.
        """
        return cls(x, y, math.radians(theta_deg), opening_px, jaw_px)

    # -- geometry ---------------------------------------------------------------------------------------------
    @property
    def centre(self) -> tuple[float, float]:
        """Centre (x, y) in pixels."""
        return (self.x, self.y)

    @property
    def area_px(self) -> float:
        """Area in square pixels."""
        return self.opening_px * self.jaw_px

    def as_array(self) -> NDArray[np.float64]:
        """Parameters as ``[x, y, angle, opening_px, jaw_px]``."""
        return np.array([self.x, self.y, self.angle, self.opening_px, self.jaw_px], dtype=np.float64)

    def corners(self) -> NDArray[np.float64]:
        """Vertices (4, 2) in (x, y) pixels, Cornell order: v0→v1 is the closing axis, v1→v2 the jaw."""
        return corners_many(self.as_array()[None, :])[0]

    def polygon(self) -> shapely.Polygon:
        """The rectangle as a shapely polygon in (x, y) pixels."""
        return shapely.Polygon(self.corners())

    def iou(self, other: GraspRectangle) -> float:
        """Exact intersection over union (Jaccard index) of the two polygons."""
        return float(iou_many(self, [other])[0])

    def angle_difference(self, other: GraspRectangle) -> float:
        """Difference of the closing axes, radians in [0, π/2]."""
        return float(angle_difference(self.angle, other.angle))

    def matches(self, truth: GraspRectangle, max_angle_deg: float = 30.0, min_iou: float = 0.25) -> bool:
        """The rectangle metric: closing axes within ``max_angle_deg`` and IoU at least ``min_iou``.

        Defaults are the standard Cornell metric (30°, 0.25); the thesis's stricter one is (20°, 0.30).
        """
        from app.core.metrics import RectangleMetric

        return RectangleMetric(max_angle_deg, min_iou).matches_any(self, [truth])


def rectangles_to_array(rectangles: Iterable[GraspRectangle]) -> NDArray[np.float64]:
    """Stack rectangles into an (n, 5) array of ``[x, y, angle, opening_px, jaw_px]``."""
    rows = [r.as_array() for r in rectangles]
    return np.stack(rows) if rows else np.empty((0, 5), dtype=np.float64)


def corners_many(params: ArrayLike) -> NDArray[np.float64]:
    """Vertices (n, 4, 2) in (x, y) pixels for an (n, 5) parameter array, in Cornell order."""
    p = np.asarray(params, dtype=np.float64).reshape(-1, 5)
    cos, sin = np.cos(p[:, 2]), np.sin(p[:, 2])
    half_open = 0.5 * p[:, 3]
    half_jaw = 0.5 * p[:, 4]
    closing = np.stack([cos, sin], axis=1) * half_open[:, None]  # along the closing axis
    jaw = np.stack([-sin, cos], axis=1) * half_jaw[:, None]  # along the plates
    centre = p[:, :2]
    return np.stack(
        [centre - closing - jaw, centre + closing - jaw, centre + closing + jaw, centre - closing + jaw],
        axis=1,
    )


def _polygons(rectangles: GraspRectangle | Sequence[GraspRectangle] | ArrayLike) -> NDArray[np.object_]:
    if isinstance(rectangles, GraspRectangle):
        params = rectangles.as_array()[None, :]
    elif isinstance(rectangles, Sequence) and rectangles and isinstance(rectangles[0], GraspRectangle):
        params = rectangles_to_array(rectangles)  # type: ignore[arg-type]
    else:
        params = np.asarray(rectangles, dtype=np.float64).reshape(-1, 5)
    return shapely.polygons(corners_many(params))


def iou_many(prediction: GraspRectangle, truths: Sequence[GraspRectangle] | ArrayLike) -> NDArray[np.float64]:
    """Exact polygon IoU of one rectangle against each of ``truths`` (rectangles or an (n, 5) array) → (n,)."""
    truth_polys = _polygons(truths)
    if truth_polys.size == 0:
        return np.empty(0, dtype=np.float64)
    pred_poly = _polygons(prediction)[0]
    inter = shapely.area(shapely.intersection(pred_poly, truth_polys))
    union = pred_poly.area + shapely.area(truth_polys) - inter
    return np.asarray(inter / union, dtype=np.float64)


def iou_pairs(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Exact polygon IoU of ``a[k]`` against ``b[k]`` for each k, (n, 5) and (n, 5) → (n,): the same operations, and
    so the same bits, as those pairs' entries of :func:`iou_matrix`."""
    polys_a, polys_b = _polygons(a), _polygons(b)
    if polys_a.size != polys_b.size:
        raise ValueError(f"iou_pairs needs as many rectangles in a as in b, got {polys_a.size} and {polys_b.size}")
    if polys_a.size == 0:
        return np.zeros(0, dtype=np.float64)
    inter = shapely.area(shapely.intersection(polys_a, polys_b))
    union = shapely.area(polys_a) + shapely.area(polys_b) - inter
    return np.asarray(inter / union, dtype=np.float64)


def iou_matrix(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Exact polygon IoU of every rectangle of ``a`` (n, 5) against every one of ``b`` (m, 5) → (n, m)."""
    polys_a, polys_b = _polygons(a), _polygons(b)
    if polys_a.size == 0 or polys_b.size == 0:
        return np.zeros((polys_a.size, polys_b.size), dtype=np.float64)
    inter = shapely.area(shapely.intersection(polys_a[:, None], polys_b[None, :]))
    union = shapely.area(polys_a)[:, None] + shapely.area(polys_b)[None, :] - inter
    return np.asarray(inter / union, dtype=np.float64)
