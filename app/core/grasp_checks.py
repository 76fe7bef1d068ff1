"""Whether a gripper can execute a grasp rectangle, in metres: finger clearance, width, centring, neighbours.

Pure functions of the frame's depth and intrinsics, the gripper, the object's mask and the others' (the
foreground), and the candidate's pad-band samples (:mod:`app.core.strip_profile`). Frames and units:

* **Support plane** — a plane fitted to the depth of the pixels around the object that belong to no object (the
  table), its normal ``up`` pointing towards the camera. **Heights** are metres above it. The gripper comes down
  along −``up`` (top-down onto the table, as a parallel grasp of a rectangle assumes); without enough support
  pixels it comes down the camera's optical axis and heights are metres nearer the camera than the farthest
  sample (``approach`` says which).
* **Lateral axes** — the rectangle's closing axis (cos a, sin a, 0) in the camera optical frame, made
  perpendicular to ``up``, and ``up`` × it across; the grasp's origin is the re-centred centre pixel's ray at the
  object's median depth.

For each candidate, from its samples' camera-frame points (metres):

* the **top** is the 95th percentile height of the object's samples in the run (what the pads close on); the
  **fingertips** come down to ``grasp_depth_m`` below it (the simulated Baxter's 2.5 cm, at most the gripper's
  finger depth), never lower than ``tip_clearance_m`` above the support;
* ``width_m`` — the lateral extent along the closing axis of the object's samples in the run that lie above the
  fingertips (the slab the pads close on), plus one sample step;
* the **fingers** stand fully open, centred on that slab: each a box ``finger_thickness_m`` (the gripper's own
  where it gives one, else the config's) along the axis beyond ±``max_opening_m`` / 2, over the band's width (the
  plate), from the fingertips up. Every sample above the
  fingertips (object, neighbour or anything else: not the table) is an **obstacle**;
* ``clearance_m`` — the signed distance, along the closing axis, from the fingers' boxes to the nearest obstacle:
  positive when both fit in free space (the margin to the object's sides, or to a neighbour outside), negative when
  an obstacle lies inside a finger's box on its way down (by how far); ``neighbour_clearance_m`` the same
  counting only other objects' samples (``None`` when no other object is within the band);
* ``finger_volume_clearance_m`` — the same signed distance in 3-D: the fingers' boxes against every object point
  near the object, wherever the camera sees it (:mod:`app.core.finger_volume`; seen obliquely, and with touching
  objects in one mask, the band's pixels can miss part of a tall object that a finger's volume holds);
* ``hand_clearance_m`` — the same for the gripper's hand above the fingers (its palm and the fingers' roots, when
  the gripper gives their sizes): how far its lowest point stays above the highest object point under it on the way
  down, negative when one lies inside it (:mod:`app.core.hand_volume`; a taller neighbour where the hand comes down);
* ``unseen_share`` — the share of the fingers' volumes that another object hides from the camera
  (:mod:`app.core.unseen_volume`: what the volume check cannot see, it cannot find; 0 with no other object);
* ``centre_offset_m`` — the lateral distance from the grasp's centre to the centroid of the object's top (its
  points within ``top_band_m`` of its highest: seen obliquely, a tall object's side would pull a plain mean off the
  middle); given the object's ``pieces`` (touching objects seen as one blob, cut apart), the top of the piece under
  the grasp's centre;
* ``antipodal_deg`` — the outline normals' angle at the contacts (:mod:`app.core.strip_profile`; the image's
  outline of the object, which from above is the sides the pads meet);
* ``edge_margin_m`` — how far inside the object's edge, across the closing axis, the plates' nearer side is
  (negative: a plate hangs over the edge and the pads squeeze a rim; :mod:`app.core.plate_edge`), from the
  object's own points wherever the camera sees them; with a gripper only (it needs the plate's width);
* ``across_offset_fraction`` — from the same points, how far the grasp's centre line lies from the middle of the
  object's extent across the closing axis, over half that extent: 0 through the middle, 1 at the object's end
  (:func:`app.core.plate_edge.across_offset_fractions`). On a round section the pads meet the surface at
  asin(fraction) from square, so past the sine of the friction cone's angle they slide off; on a box, the grip
  near its end lets it pivot out as the arm rises.

**Vetoes** (physics, no weight): with a gripper, a rectangle with no object between its jaws, an object wider than the
opening less ``width_margin_m`` on each side, narrower than the gripper closes, or a finger meeting an obstacle
(clearance below zero) cannot be executed, nor can one whose fingers' volumes in 3-D hold an object point
(``CheckConfig.finger_volume_veto``), and, when ``CheckConfig.unseen_veto`` asks, one whose unseen share exceeds
``unseen_veto_share``, and (``CheckConfig.across_offset_veto``, on by default) one whose ``across_offset_fraction``
exceeds ``across_offset_limit``, and (``CheckConfig.friction_cone_veto``, off by default) one whose ``antipodal_deg``
exceeds ``friction_cone_deg``: two contacts whose normals lie outside the friction cone about the closing axis cannot
hold by friction, and (``CheckConfig.hand_veto``, off by default) one whose hand meets an object point on the way down
(``hand_clearance_m`` below zero). Without a gripper nothing is vetoed; without depth or intrinsics the checks in metres
are skipped, and :attr:`GraspChecks.skipped` says which and why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from app.core.finger_volume import (
    MAX_POINTS,
    FingerGeometry,
    ObjectCloud,
    finger_volume_clearance,
    fingertip_heights,
)
from app.core.gripper import Gripper
from app.core.hand_volume import HandGeometry, hand_clearance
from app.core.plate_edge import across_extents, across_offset_fractions, edge_margins
from app.core.rgbd import RGBDFrame
from app.core.strip_profile import ObjectShape, StripProfiles, columns_along, join_profiles, strip_profiles
from app.core.unseen_volume import DepthView, unseen_shares

#: Samples of the support in a candidate's band needed to take its height there rather than the plane's.
MIN_SUPPORT_SAMPLES = 10
#: Pixels around the object's box whose support pixels the plane is fitted to: near enough that a curved table is
#: locally flat (on Cornell's, 100 px put the plane 1.8 cm off the table beside the object, 20 px 4 mm).
PLANE_PAD_PX = 30
#: How far beyond the object's box (in fingers' reaches: half the widest opening, a finger and a centimetre, in
#: pixels at the object's depth) the object pixels for the fingers' volumes are taken: seen obliquely, a tall
#: neighbour's top lies farther off in the image than its foot.
CLOUD_PAD_REACHES = 2.0
#: About how many pixels the support plane, the object's depth and its top are each measured on (a subsample).
PLANE_SAMPLES = 1500
#: The most ``across_offset_fraction`` a grasp may have: sin 43.5°. On a round section the pads meet the surface at
#: asin(fraction) from square, and 43.5° = atan 0.95 is the friction cone of the simulated objects' friction; on a
#: box, a grip that far out lets it pivot off (``reports/studies/across_offset/``).
ACROSS_OFFSET_LIMIT = math.sin(math.radians(43.5))
#: The friction cone's half-angle (degrees) for :attr:`CheckConfig.friction_cone_veto`: atan 0.95, the friction of
#: the simulated objects (robosuite's pads have none of their own, and MuJoCo takes the larger of the two).
FRICTION_CONE_DEG = math.degrees(math.atan(0.95))
CHECK_NAMES = (
    "clearance_m",
    "neighbour_clearance_m",
    "finger_volume_clearance_m",
    "hand_clearance_m",
    "width_m",
    "antipodal_deg",
    "centre_offset_m",
    "edge_margin_m",
    "across_offset_fraction",
    "unseen_share",
)


@dataclass(frozen=True)
class CheckConfig:
    """The checks' physical constants, metres: how far below the object's top the pads close, how close to the
    support the fingertips may come, the fingers' thickness along the closing axis (grippers rarely publish it; about
    a centimetre for the presets), the free space wanted on each side of the object, the top band of the centroid,
    and the height above the fingertips from which a sample is an obstacle. ``finger_volume``: check the fingers'
    volumes in 3-D at all (:mod:`app.core.finger_volume`; false: the checks as before it, e.g. to time it);
    ``finger_volume_veto``: veto a grasp whose fingers' volumes hold an object point (it is reported either way);
    ``edge_margin``: measure the plates' edge margin (:mod:`app.core.plate_edge`; false: not, e.g. to time it);
    ``unseen``: measure the fingers' unseen share (:mod:`app.core.unseen_volume`; false: not, e.g. to time it);
    ``unseen_tolerance_m``: how much nearer than a finger's sample another object's pixel must be to hide it;
    ``unseen_veto``: veto a grasp whose unseen share exceeds ``unseen_veto_share`` (reported either way);
    ``across_offset_veto``: veto a grasp whose ``across_offset_fraction`` exceeds ``across_offset_limit`` (the
    fraction is reported either way; the default since ``reports/studies/across_offset/``);
    ``friction_cone_veto``: veto a grasp whose ``antipodal_deg`` exceeds ``friction_cone_deg`` (atan 0.95, the
    simulated objects' friction, by default; not adopted, ``reports/studies/friction_cone_paired/``);
    ``hand_veto``: veto a grasp whose ``hand_clearance_m`` is below zero (reported either way, with a gripper that
    gives its hand; off until ``reports/studies/hand_volume_paired/``);
    ``piece_edges``: given the object's pieces (:class:`GraspChecker`), measure ``edge_margin_m`` and
    ``across_offset_fraction`` (and so the across-offset veto) on the points of the piece under the grasp's centre,
    not the whole blob's (off until ``reports/studies/piece_edges/``); ``piece_profiles``: given the object's pieces,
    sample each candidate's pad band on the piece under its centre, not the whole blob: its run, so its re-centring,
    width, top and contacts' outline normals are that piece's (every other piece stays an obstacle; off until
    ``reports/studies/piece_profiles/``)."""

    grasp_depth_m: float = 0.025
    tip_clearance_m: float = 0.005
    finger_thickness_m: float = 0.01
    width_margin_m: float = 0.003
    top_band_m: float = 0.008
    obstacle_height_m: float = 0.003
    finger_volume: bool = True
    finger_volume_veto: bool = True
    edge_margin: bool = True
    unseen: bool = True
    unseen_tolerance_m: float = 0.01
    unseen_veto: bool = False
    unseen_veto_share: float = 0.0
    across_offset_veto: bool = True
    across_offset_limit: float = ACROSS_OFFSET_LIMIT
    friction_cone_veto: bool = False
    friction_cone_deg: float = FRICTION_CONE_DEG
    hand_veto: bool = False
    piece_edges: bool = False
    piece_profiles: bool = False

    def __post_init__(self) -> None:
        if not 0 < self.across_offset_limit <= 1:
            raise ValueError(f"across_offset_limit must be in (0, 1], got {self.across_offset_limit}")
        if not 0 < self.friction_cone_deg < 90:
            raise ValueError(f"friction_cone_deg must be in (0, 90), got {self.friction_cone_deg}")


@dataclass(frozen=True)
class GraspCheck:
    """One candidate's checks (metres and degrees; ``None`` where skipped), ``vetoed`` the reason it cannot be executed
    (``None`` when it can, or nothing was checked), ``recentred`` its rectangle (x, y, angle, opening, jaw) moved onto
    the object's middle along its closing axis, and ``finger_volume_clearance_m`` the fingers' clearance in 3-D
    (:mod:`app.core.finger_volume`; ``None`` where skipped or no object point is near a finger), ``edge_margin_m`` the
    plates' margin inside the object's edge (:mod:`app.core.plate_edge`; ``None`` where skipped or no point of the
    object lies between the pads), ``across_offset_fraction`` where across the object's extent the grasp's centre line
    lies (0 the middle, 1 the end; ``None`` where the edge margin is), and ``unseen_share`` the share of the fingers'
    volumes another object hides (:mod:`app.core.unseen_volume`; ``None`` where the volumes were not checked),
    ``hand_clearance_m`` the hand's clearance above the object points under it (:mod:`app.core.hand_volume`; ``None``
    where skipped or no object point is under it); ``squared_turn_deg`` and ``squared_shift_px`` how far the rectangle
    checked was turned and moved across its axis from the ranked one to square it to the object's outline
    (:mod:`app.core.squaring`; ``None`` where it was not).
    """

    clearance_m: float | None
    neighbour_clearance_m: float | None
    width_m: float | None
    antipodal_deg: float | None
    centre_offset_m: float | None
    vetoed: str | None
    recentred: tuple[float, float, float, float, float]
    finger_volume_clearance_m: float | None = None
    edge_margin_m: float | None = None
    unseen_share: float | None = None
    across_offset_fraction: float | None = None
    hand_clearance_m: float | None = None
    squared_turn_deg: float | None = None
    squared_shift_px: float | None = None


@dataclass(frozen=True, eq=False)
class GraspChecks:
    """The checks of the rectangles checked, in their order; what was skipped and why (by check name); and the
    direction the gripper comes in along (``support_normal``, ``optical_axis``; ``None`` without metres)."""

    checks: list[GraspCheck]
    skipped: dict[str, str] = field(default_factory=dict)
    approach: str | None = None


@dataclass(frozen=True, eq=False)
class _Scene:
    """Per object, once: the frame, the support plane (``up``, and ``up`` · a point of it), the object's top, and
    (with a gripper) the object points near it, for the fingers' volumes, and its own points, for the plates' edge
    margin."""

    frame: RGBDFrame
    up: NDArray[np.float64]
    origin_height: float
    approach: str
    top_centroid: NDArray[np.float64] | None
    object_depth_m: float
    cloud: ObjectCloud | None = None
    own: ObjectCloud | None = None
    #: With the object's pieces (:class:`GraspChecker`'s ``pieces``): the label map (H, W; 0 off the object), and
    #: each piece's top centroid (``piece_tops[k - 1]`` for label k; ``None`` where it has no depth).
    pieces: NDArray[np.int32] | None = None
    piece_tops: tuple[NDArray[np.float64] | None, ...] = ()
    #: With ``CheckConfig.piece_edges``: each piece's own cloud (``piece_owns[k - 1]`` for label k).
    piece_owns: tuple[ObjectCloud, ...] = ()

    def points(self, flat: NDArray[np.integer]) -> NDArray[np.float64]:
        """(..., 3) camera-frame points (metres) of the pixels at flat indices ``flat`` (NaN without depth or
        outside the frame, where ``flat`` is −1)."""
        return camera_points(self.frame, flat)


def camera_points(frame: RGBDFrame, flat: NDArray[np.integer]) -> NDArray[np.float64]:
    """(..., 3) camera optical frame points (metres) of the pixels at row-major flat indices ``flat`` (−1: none,
    NaN); only those pixels are back-projected, not the whole frame."""
    assert frame.depth_m is not None and frame.intrinsics is not None
    k = frame.intrinsics
    width = frame.shape[1]
    safe = np.maximum(flat, 0)
    z = np.where(flat >= 0, frame.depth_m.ravel()[safe], np.nan).astype(np.float64)
    x = ((safe % width) - k.cx) / k.fx * z
    y = ((safe // width) - k.cy) / k.fy * z
    return np.stack([x, y, z], axis=-1)


def _support_plane(
    frame: RGBDFrame, objects: NDArray[np.bool_], shape: ObjectShape, pad_px: int
) -> tuple[NDArray[np.float64], float] | None:
    """``(up, up · p0)`` of a plane fitted to the pixels around the object that are no object's (least squares,
    then again on the points within 1 cm of it), about ``PLANE_SAMPLES`` of them; ``None`` with fewer than 30."""
    h, w = shape.mask.shape
    bx0, by0, bx1, by1 = shape.box
    y0, y1 = max(0, by0 - pad_px), min(h, by1 + pad_px)
    x0, x1 = max(0, bx0 - pad_px), min(w, bx1 + pad_px)
    step = max(1, int(math.sqrt((y1 - y0) * (x1 - x0) / PLANE_SAMPLES)))
    rows, cols = np.mgrid[y0:y1:step, x0:x1:step]
    flat = (rows * w + cols).ravel()
    flat = flat[~(objects.ravel()[flat] | shape.mask.ravel()[flat])]
    ring = camera_points(frame, flat)
    ring = ring[np.isfinite(ring).all(axis=1)]
    for _ in range(2):
        if ring.shape[0] < 30:
            return None
        centre = ring.mean(axis=0)
        offsets = ring - centre
        normal = np.linalg.eigh(offsets.T @ offsets)[1][:, 0]  # the least-spread direction
        if normal[2] > 0:  # towards the camera: the camera looks along +z
            normal = -normal
        distance = np.abs((ring - centre) @ normal)
        ring = ring[distance < 0.01]
    return normal, float(centre @ normal)


def _scene(
    frame: RGBDFrame,
    shape: ObjectShape,
    objects: NDArray[np.bool_],
    pad_px: int,
    config: CheckConfig,
    cloud_pad_px: int | None = None,
    own_points: bool = False,
    pieces: NDArray[np.int32] | None = None,
) -> _Scene:
    """The object's :class:`_Scene`; its cloud holds the object pixels within ``cloud_pad_px`` of its box (none
    when ``None``), with ``own_points`` its own cloud the object's pixels, and with ``pieces`` (a label map of the
    object's pieces) each piece's top centroid."""
    plane = _support_plane(frame, objects, shape, pad_px)
    flat = np.flatnonzero(shape.mask.ravel())
    own = camera_points(frame, flat[:: max(1, flat.size // PLANE_SAMPLES)])
    own = own[np.isfinite(own).all(axis=1)]
    depth = float(np.median(own[:, 2])) if own.size else float("nan")
    if plane is None:
        up = np.array([0.0, 0.0, -1.0])
        origin = float(-np.nanmax(frame.depth_m)) if frame.depth_m is not None else 0.0
        approach = "optical_axis"
    else:
        up, origin = plane
        approach = "support_normal"
    centroid = _top_centroid(own, up, origin, config.top_band_m)
    piece_tops: tuple[NDArray[np.float64] | None, ...] = ()
    if pieces is not None:
        flat = np.flatnonzero(pieces.ravel())
        labels = pieces.ravel()[flat]
        piece_tops = tuple(
            _top_centroid(_sampled_points(frame, flat[labels == k]), up, origin, config.top_band_m)
            for k in range(1, int(labels.max()) + 1)
        )
    cloud = None
    if cloud_pad_px is not None:
        cloud = ObjectCloud.around(_window_points(frame, objects | shape.mask, shape, cloud_pad_px), up, origin)
    own_cloud = ObjectCloud.around(_window_points(frame, shape.mask, shape, 0), up, origin) if own_points else None
    piece_owns: tuple[ObjectCloud, ...] = ()
    if pieces is not None and own_points and config.piece_edges:
        piece_owns = tuple(
            ObjectCloud.around(_window_points(frame, pieces == k, shape, 0), up, origin)
            for k in range(1, len(piece_tops) + 1)
        )
    return _Scene(frame, up, origin, approach, centroid, depth, cloud, own_cloud, pieces, piece_tops, piece_owns)


def _tops_under(scene: _Scene, centre_px: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """(m, 3) the top centroid each grasp's centre offset is measured from: that of the piece under its centre
    pixel ``centre_px`` (m, 2), where the scene has pieces and that piece a top, else the object's; ``None`` when
    the object has no top."""
    if scene.top_centroid is None:
        return None
    tops = np.repeat(scene.top_centroid[None, :], len(centre_px), axis=0)
    if scene.pieces is None or not scene.piece_tops:
        return tops
    for i, label in enumerate(_pieces_under(scene.pieces, centre_px)):
        top = scene.piece_tops[label - 1] if label > 0 else None
        if top is not None:
            tops[i] = top
    return tops


def _pieces_under(pieces: NDArray[np.int32], centre_px: NDArray[np.float64]) -> NDArray[np.int32]:
    """(m,) the piece label (0: none) under each grasp's centre pixel ``centre_px`` (m, 2; NaN or outside: clipped
    to the frame)."""
    h, w = pieces.shape
    cols = np.clip(np.round(np.nan_to_num(centre_px[:, 0], nan=-1.0)).astype(int), 0, w - 1)
    rows = np.clip(np.round(np.nan_to_num(centre_px[:, 1], nan=-1.0)).astype(int), 0, h - 1)
    return pieces[rows, cols]


def _sampled_points(frame: RGBDFrame, flat: NDArray[np.integer]) -> NDArray[np.float64]:
    """(N, 3) camera-frame points of at most ~:data:`PLANE_SAMPLES` of the pixels at ascending flat indices
    ``flat`` with depth (every k-th, as the object's own top samples its mask)."""
    points = camera_points(frame, flat[:: max(1, flat.size // PLANE_SAMPLES)])
    return points[np.isfinite(points).all(axis=1)]


def _top_centroid(
    points: NDArray[np.float64], up: NDArray[np.float64], origin: float, band_m: float
) -> NDArray[np.float64] | None:
    """The centroid of the ``points`` within ``band_m`` of their highest above the plane ``(up, origin)`` (the
    99th percentile), or ``None`` without points."""
    if not points.shape[0]:
        return None
    heights = points @ up - origin
    return points[heights >= np.percentile(heights, 99) - band_m].mean(axis=0)


def _window_points(
    frame: RGBDFrame, objects: NDArray[np.bool_], shape: ObjectShape, pad_px: int
) -> NDArray[np.float64]:
    """(P, 3) camera-frame points of the ``objects`` pixels within ``pad_px`` of the object's box, on a regular grid
    of pixels coarse enough that at most about :data:`app.core.finger_volume.MAX_POINTS` are taken."""
    h, w = objects.shape
    bx0, by0, bx1, by1 = shape.box
    y0, y1 = max(0, by0 - pad_px), min(h, by1 + pad_px)
    x0, x1 = max(0, bx0 - pad_px), min(w, bx1 + pad_px)
    step = max(1, math.ceil(math.sqrt(np.count_nonzero(objects[y0:y1, x0:x1]) / MAX_POINTS)))
    rows, cols = np.nonzero(objects[y0:y1:step, x0:x1:step])
    return camera_points(frame, (rows * step + y0) * w + cols * step + x0)


def _masked_rows(values: NDArray[np.float64], keep: NDArray[np.bool_]) -> NDArray[np.float64]:
    """(m, k) each candidate's samples (flattened), NaN where not kept."""
    return np.where(keep, values, np.nan).reshape(values.shape[0], -1)


def _row_percentile(values: NDArray[np.float64], keep: NDArray[np.bool_], q: float) -> NDArray[np.float64]:
    """(m,) the ``q``th percentile of each candidate's kept samples (NaN where none is kept)."""
    rows = _masked_rows(values, keep)
    count = np.isfinite(rows).sum(axis=1)
    ordered = np.sort(rows, axis=1)  # NaN last
    position = np.maximum(count - 1, 0) * q / 100.0
    low = np.floor(position).astype(np.intp)
    high = np.minimum(low + 1, np.maximum(count - 1, 0))
    index = np.arange(rows.shape[0])
    weight = position - low
    value = ordered[index, low] * (1 - weight) + ordered[index, high] * weight
    return np.where(count > 0, value, np.nan)


def _check_many(
    scene: _Scene,
    profile: StripProfiles,
    frame: RGBDFrame,
    neighbours: NDArray[np.bool_] | None,
    gripper: Gripper | None,
    config: CheckConfig,
) -> list[GraspCheck]:
    """The checks of every row of ``profile``, all rows at once."""
    params = profile.params
    m = params.shape[0]
    k = frame.intrinsics
    assert k is not None
    pixels = profile.pixels  # (m, across, along)
    valid = pixels >= 0
    points = scene.points(pixels)
    finite = np.isfinite(points).all(axis=-1)
    heights = np.nan_to_num(points @ scene.up - scene.origin_height)
    # Heights from the support seen in each band (its samples on no object): a table is rarely flat over the
    # whole neighbourhood the plane was fitted to (Cornell's is curved by centimetres), and it is the support under
    # the fingers that stops them.
    support = finite & ~profile.on_any
    local = _row_percentile(heights, support, 50.0)
    enough = support.sum(axis=(1, 2)) >= MIN_SUPPORT_SAMPLES
    heights = heights - np.where(enough, np.nan_to_num(local), 0.0)[:, None, None]
    columns = np.arange(pixels.shape[2])
    in_run = (columns[None, :] >= profile.run[:, :1]) & (columns[None, :] <= profile.run[:, 1:2])
    own = profile.on_object & finite & in_run[:, None, :]
    top = _row_percentile(heights, own, 95.0)
    finger = config.grasp_depth_m if gripper is None or gripper.finger_depth_m is None else gripper.finger_depth_m
    tip = fingertip_heights(top, min(config.grasp_depth_m, finger), config.tip_clearance_m)
    slab = own & (heights >= tip[:, None, None])
    closing = np.stack([np.cos(params[:, 2]), np.sin(params[:, 2]), np.zeros(m)], axis=1)
    axis = closing - (closing @ scene.up)[:, None] * scene.up
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    z = scene.object_depth_m
    origin = np.stack([(params[:, 0] - k.cx) / k.fx * z, (params[:, 1] - k.cy) / k.fy * z, np.full(m, z)], axis=1)
    along = np.nan_to_num(np.einsum("maln,mn->mal", points - origin[:, None, None, :], axis))
    metres_per_px = z / math.sqrt(k.fx * k.fy)
    step_m = (profile.along_px[:, 1] - profile.along_px[:, 0]) * metres_per_px
    has_slab = slab.any(axis=(1, 2))
    low = np.where(slab, along, np.inf).min(axis=(1, 2))
    high = np.where(slab, along, -np.inf).max(axis=(1, 2))
    low, high = np.where(has_slab, low, 0.0), np.where(has_slab, high, 0.0)
    width = high - low + step_m
    middle = (low + high) / 2
    # The grasp's centre in 3-D: the slab's middle along the axis, its median across it, at the top's height; its
    # pixel is the re-centred rectangle's (seen obliquely, an object's visible side is part of its mask, so a
    # middle found along the image's axis would lie down its side).
    across_axis = np.cross(scene.up, axis)
    across = np.nan_to_num(np.einsum("maln,mn->mal", points - origin[:, None, None, :], across_axis))
    across_middle = np.nan_to_num(_row_percentile(across, slab, 50.0))
    origin_height = origin @ scene.up - scene.origin_height - np.where(enough, np.nan_to_num(local), 0.0)
    lift = np.where(np.isfinite(top), top, 0.0) - origin_height
    centre = origin + middle[:, None] * axis + across_middle[:, None] * across_axis + lift[:, None] * scene.up
    centre_px = np.stack([k.fx * centre[:, 0] / centre[:, 2] + k.cx, k.fy * centre[:, 1] / centre[:, 2] + k.cy], 1)
    offset = None
    tops = _tops_under(scene, centre_px)
    if tops is not None:
        lateral = centre - tops
        lateral -= (lateral @ scene.up)[:, None] * scene.up
        offset = np.linalg.norm(lateral, axis=1)
    clearance = neighbour = volume = edge = unseen = fraction = hand = None
    if gripper is not None and scene.own is not None:
        depth_m = min(config.grasp_depth_m, finger)
        plate_m = gripper.plate_width_m
        high, low = across_extents(scene.own, centre, axis, width, plate_m, depth_m, config.tip_clearance_m)
        if scene.piece_owns and scene.pieces is not None:
            labels = _pieces_under(scene.pieces, centre_px)
            for k in np.unique(labels[labels > 0]):
                on = labels == k
                high[on], low[on] = across_extents(
                    scene.piece_owns[k - 1], centre[on], axis[on], width[on], plate_m, depth_m, config.tip_clearance_m
                )
        edge = np.where(has_slab, edge_margins(high, low, plate_m), np.nan)
        fraction = np.where(has_slab, across_offset_fractions(high, low), np.nan)
    if gripper is not None:
        obstacles = finite & (heights > tip[:, None, None] + config.obstacle_height_m)
        half = gripper.max_opening_m / 2
        s = along - middle[:, None, None]
        thickness = finger_thickness_m(gripper, config)
        plus = np.maximum(half - s, s - half - thickness)
        minus = np.maximum(s + half, -half - thickness - s)
        distances = np.minimum(plus, minus)
        clearance = np.where(obstacles, distances, np.inf).min(axis=(1, 2))
        if neighbours is not None:
            theirs = neighbours.ravel()[np.maximum(pixels, 0)] & valid & obstacles
            neighbour = np.where(theirs, distances, np.inf).min(axis=(1, 2))
        if scene.cloud is not None:
            third_m = np.maximum(params[:, 3] * metres_per_px / 6, step_m)  # the pose's middle strip, half of it
            volume, unseen, hand = _finger_volume(
                scene, neighbours, points, finite, along, middle, third_m, centre_px, axis, width, gripper, config
            )
            volume = np.where(has_slab, volume, np.inf)
            hand = None if hand is None else np.where(has_slab, hand, np.inf)
            unseen = np.where(has_slab, unseen, np.nan)
    checks = []
    for i in range(m):
        antipodal = None if not np.isfinite(profile.antipodal_deg[i]) else float(profile.antipodal_deg[i])
        if not profile.has_run[i] or not own[i].any():
            why = "no object between the jaws" if not profile.has_run[i] else "no depth on the object"
            vetoed = why if gripper is not None else None
            checks.append(GraspCheck(None, None, None, antipodal, None, vetoed, tuple(float(v) for v in params[i])))  # type: ignore[arg-type]
            continue
        finger_gap = None if clearance is None or not np.isfinite(clearance[i]) else float(clearance[i])
        near = None if neighbour is None or not np.isfinite(neighbour[i]) else float(neighbour[i])
        in_3d = None if volume is None or not np.isfinite(volume[i]) else float(volume[i])
        palm = None if hand is None or not np.isfinite(hand[i]) else float(hand[i])
        inside = None if edge is None or not np.isfinite(edge[i]) else float(edge[i])
        hidden = None if unseen is None or not np.isfinite(unseen[i]) else float(unseen[i])
        off_middle = None if fraction is None or not np.isfinite(fraction[i]) else float(fraction[i])
        vetoed = None
        if gripper is not None:
            across = f"the object is {width[i] * 100:.1f} cm across"
            if width[i] > gripper.max_opening_m - 2 * config.width_margin_m:
                vetoed = f"{across}; the gripper opens {gripper.max_opening_m * 100:.1f} cm"
            elif width[i] < gripper.min_opening_m:
                vetoed = f"{across}; the gripper closes to {gripper.min_opening_m * 100:.1f} cm"
            elif finger_gap is not None and finger_gap < 0:
                who = "a neighbouring object" if near is not None and near < 0 else "the scene"
                vetoed = f"a finger meets {who} on the way down ({finger_gap * 100:.1f} cm)"
            elif config.finger_volume_veto and in_3d is not None and in_3d < 0:
                vetoed = f"a finger's volume holds an object point, seen in 3-D ({in_3d * 100:.1f} cm)"
            elif config.unseen_veto and hidden is not None and hidden > config.unseen_veto_share:
                vetoed = f"another object hides {hidden * 100:.0f} % of the fingers' volumes from the camera"
            elif config.across_offset_veto and off_middle is not None and off_middle > config.across_offset_limit:
                vetoed = (
                    f"the grasp is {off_middle:.2f} of the way from the object's middle to its end "
                    f"(at most {config.across_offset_limit:.3f})"
                )
            elif config.hand_veto and palm is not None and palm < 0:
                vetoed = f"the gripper's hand meets an object on the way down ({palm * 100:.1f} cm)"
            elif config.friction_cone_veto and antipodal is not None and antipodal > config.friction_cone_deg:
                vetoed = (
                    f"the contacts' normals are {antipodal:.0f}° off the closing axis, outside the friction cone "
                    f"({config.friction_cone_deg:.1f}°)"
                )
        moved = (float(centre_px[i, 0]), float(centre_px[i, 1]))
        checks.append(
            GraspCheck(
                clearance_m=finger_gap,
                neighbour_clearance_m=near,
                width_m=float(width[i]),
                antipodal_deg=antipodal,
                centre_offset_m=None if offset is None else float(offset[i]),
                vetoed=vetoed,
                recentred=(*moved, *(float(v) for v in params[i, 2:])),  # type: ignore[arg-type]
                finger_volume_clearance_m=in_3d,
                hand_clearance_m=palm,
                edge_margin_m=inside,
                unseen_share=hidden,
                across_offset_fraction=off_middle,
            )
        )
    return checks


def finger_thickness_m(gripper: Gripper, config: CheckConfig) -> float:
    """The fingers' thickness along the closing axis (metres): the gripper's own where it says, else the checks'."""
    return config.finger_thickness_m if gripper.finger_thickness_m is None else gripper.finger_thickness_m


def _finger_volume(
    scene: _Scene,
    neighbours: NDArray[np.bool_] | None,
    points: NDArray[np.float64],
    finite: NDArray[np.bool_],
    along: NDArray[np.float64],
    middle: NDArray[np.float64],
    third_m: NDArray[np.float64],
    centre_px: NDArray[np.float64],
    axis: NDArray[np.float64],
    width: NDArray[np.float64],
    gripper: Gripper,
    config: CheckConfig,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None]:
    """(m,) the fingers' clearance in 3-D (:func:`app.core.finger_volume.finger_volume_clearance`), (m,) their unseen
    share (:func:`app.core.unseen_volume.unseen_shares`, hidden by ``neighbours``; NaN where no object point lies
    between the pads) and (m,) the hand's clearance (:func:`app.core.hand_volume.hand_clearance`; ``None`` when the
    gripper gives no hand) at the point the pose puts the grasp at: the re-centred centre pixel's ray at the median
    depth of the band's samples within ``third_m`` of the slab's middle along the axis (:mod:`app.core.pose`: the middle
    strip's median camera z), or, without depth there, the object's median depth.
    """
    assert scene.cloud is not None and scene.frame.intrinsics is not None
    k = scene.frame.intrinsics
    strip = finite & (np.abs(along - middle[:, None, None]) <= third_m[:, None, None])
    depth = _row_percentile(points[..., 2], strip, 50.0)
    rays = np.stack([(centre_px[:, 0] - k.cx) / k.fx, (centre_px[:, 1] - k.cy) / k.fy, np.ones(len(depth))], axis=1)
    depth = np.where(np.isfinite(depth), depth, scene.object_depth_m)
    grasp_points = rays * depth[:, None]
    finger = config.grasp_depth_m if gripper.finger_depth_m is None else gripper.finger_depth_m
    fingers = FingerGeometry(
        max_opening_m=gripper.max_opening_m,
        plate_width_m=gripper.plate_width_m,
        thickness_m=finger_thickness_m(gripper, config),
        grasp_depth_m=min(config.grasp_depth_m, finger),
        tip_clearance_m=config.tip_clearance_m,
        obstacle_height_m=config.obstacle_height_m,
    )
    clearance, top = finger_volume_clearance(scene.cloud, grasp_points, axis, width, fingers)
    hand = None
    if gripper.has_hand:
        assert gripper.hand_length_m and gripper.hand_width_m and gripper.hand_above_tips_m
        palm = HandGeometry(gripper.hand_length_m, gripper.hand_width_m, gripper.hand_above_tips_m)
        tips_m = fingertip_heights(top, fingers.grasp_depth_m, fingers.tip_clearance_m)
        hand = hand_clearance(scene.cloud, grasp_points, axis, tips_m, palm)
    if not config.unseen:
        return clearance, np.full(len(clearance), np.nan), hand
    if neighbours is None:  # no other object in the frame: nothing hides a finger
        unseen = np.zeros(len(clearance))
    else:
        assert scene.frame.depth_m is not None
        view = DepthView(scene.frame.depth_m, k, neighbours)
        tips = fingertip_heights(np.nan_to_num(top, nan=0.0), fingers.grasp_depth_m, fingers.tip_clearance_m)
        unseen = unseen_shares(
            view, scene.up, scene.origin_height, grasp_points, axis, tips, fingers, finger, config.unseen_tolerance_m
        )
    return clearance, np.where(np.isfinite(top), unseen, np.nan), hand


class GraspChecker:
    """The checks of one object's rectangles (see the module docstring), for as many batches of them as a ranking
    needs: the support plane and the object's top are found once, on the first batch."""

    def __init__(
        self,
        frame: RGBDFrame,
        shape: ObjectShape,
        objects: NDArray[np.bool_],
        gripper: Gripper | None,
        config: CheckConfig | None = None,
        pieces: NDArray[np.int32] | None = None,
    ) -> None:
        self.frame, self.shape, self.gripper = frame, shape, gripper
        #: The object's pieces where it was cut at its depth jumps (a label map, 0 off the object; ``None``: one
        #: piece): each grasp's ``centre_offset_m`` is measured from the top of the piece under its centre.
        self.pieces = pieces
        self.config = config or CheckConfig()
        self.objects = objects
        self.neighbours = objects & ~shape.mask
        self.skipped: dict[str, str] = {}
        if not self.neighbours.any():
            self.neighbours = None
            self.skipped["neighbour_clearance_m"] = "one object in the frame"
        self.metric = frame.depth_m is not None and frame.intrinsics is not None
        if not self.metric:
            reason = "no depth" if frame.depth_m is None else "no intrinsics"
            for name in CHECK_NAMES:
                if name != "antipodal_deg":
                    self.skipped.setdefault(name, f"{reason}: the checks in metres need depth and intrinsics")
        elif gripper is None:
            self.skipped["clearance_m"] = "no gripper given: the fingers' clearance needs its opening and fingers"
            self.skipped.setdefault("neighbour_clearance_m", self.skipped["clearance_m"])
            self.skipped["finger_volume_clearance_m"] = self.skipped["clearance_m"]
            self.skipped["edge_margin_m"] = "no gripper given: the plates' edge margin needs their width"
            self.skipped["across_offset_fraction"] = "no gripper given: it is measured where the pads close"
            self.skipped["unseen_share"] = self.skipped["clearance_m"]
            self.skipped["hand_clearance_m"] = self.skipped["clearance_m"]
        elif not gripper.has_hand:
            self.skipped["hand_clearance_m"] = (
                "the gripper gives no hand sizes (hand_length_m, hand_width_m, hand_above_tips_m)"
            )
        if not self.config.finger_volume:
            self.skipped.setdefault("finger_volume_clearance_m", "the fingers' volume check is turned off")
            self.skipped.setdefault("hand_clearance_m", "the fingers' volume check is turned off")
            self.skipped.setdefault("unseen_share", "the fingers' volume check is turned off")
        if not self.config.edge_margin:
            self.skipped.setdefault("edge_margin_m", "the plates' edge margin check is turned off")
            self.skipped.setdefault("across_offset_fraction", "the plates' edge margin check is turned off")
        if not self.config.unseen:
            self.skipped.setdefault("unseen_share", "the fingers' unseen share is turned off")
        self._scene: _Scene | None = None
        self._reach_px = 0.0
        self._piece_shapes: dict[int, ObjectShape] = {}

    def top_centre_px(self) -> NDArray[np.float64] | None:
        """The pixel (x, y) of the object's top centroid (see the module docstring), ``None`` without depth and
        intrinsics or without depth on the object."""
        if not self.metric:
            return None
        centroid = self._prepare().top_centroid
        k = self.frame.intrinsics
        if centroid is None or k is None or centroid[2] <= 0:
            return None
        return np.array([k.fx * centroid[0] / centroid[2] + k.cx, k.fy * centroid[1] / centroid[2] + k.cy])

    @property
    def approach(self) -> str | None:
        """The direction the gripper comes in along, once a batch was checked in metres (else ``None``)."""
        return None if self._scene is None else self._scene.approach

    def _prepare(self) -> _Scene:
        if self._scene is None:
            frame, mask = self.frame, self.shape.mask
            assert frame.depth_m is not None and frame.intrinsics is not None
            flat = np.flatnonzero(mask.ravel())
            depths = frame.depth_m.ravel()[flat[:: max(1, flat.size // PLANE_SAMPLES)]]
            depths = depths[np.isfinite(depths)]
            depth = float(np.median(depths)) if depths.size else math.nan
            if self.gripper is not None and math.isfinite(depth):
                k = frame.intrinsics
                reach_m = self.gripper.max_opening_m / 2 + finger_thickness_m(self.gripper, self.config) + 0.01
                self._reach_px = reach_m * math.sqrt(k.fx * k.fy) / depth
            wanted = self.gripper is not None and self.config.finger_volume
            cloud_pad = math.ceil(CLOUD_PAD_REACHES * self._reach_px) if wanted else None
            own = self.gripper is not None and self.config.edge_margin
            self._scene = _scene(
                frame, self.shape, self.objects, PLANE_PAD_PX, self.config, cloud_pad, own, self.pieces
            )
        return self._scene

    def profiles(self, params: NDArray[np.float64]) -> StripProfiles:
        """The pad-band profiles of rectangles ``params`` (m, 5), frame pixels, as :meth:`check` samples them
        (with metres only: their reach is the gripper's)."""
        params = np.asarray(params, dtype=np.float64).reshape(-1, 5)
        self._prepare()
        reach = np.maximum(params[:, 3], self._reach_px)
        if self.pieces is None or not self.config.piece_profiles:
            return strip_profiles(self.shape, params, reach, self.objects)
        # CheckConfig.piece_profiles: each rectangle sampled on the piece under its centre (the blob where none is).
        n_along = columns_along(reach)
        labels = _pieces_under(self.pieces, params[:, :2])
        parts = []
        for label in np.unique(labels):
            rows = np.flatnonzero(labels == label)
            shape = self.shape if label == 0 else self._piece_shape(int(label))
            parts.append((rows, strip_profiles(shape, params[rows], reach[rows], self.objects, n_along)))
        return join_profiles(parts, len(params))

    def _piece_shape(self, label: int) -> ObjectShape:
        """The shape of piece ``label`` of :attr:`pieces` (made once)."""
        if label not in self._piece_shapes:
            assert self.pieces is not None
            self._piece_shapes[label] = ObjectShape.of(self.pieces == label)
        return self._piece_shapes[label]

    def check(self, params: NDArray[np.float64]) -> GraspChecks:
        """The checks of rectangles ``params`` (m, 5), frame pixels, already re-centred on the object
        (:meth:`app.core.strip_profile.StripProfiles.recentred`)."""
        params = np.asarray(params, dtype=np.float64).reshape(-1, 5)
        if not self.metric:
            profile = strip_profiles(self.shape, params)
            checks = [
                GraspCheck(
                    None, None, None, None if np.isnan(a) else float(a), None, None, tuple(float(v) for v in row)
                )  # type: ignore[arg-type]
                for a, row in zip(profile.antipodal_deg, params, strict=True)
            ]
            return GraspChecks(checks, dict(self.skipped), None)
        scene = self._prepare()
        checks = _check_many(scene, self.profiles(params), self.frame, self.neighbours, self.gripper, self.config)
        return GraspChecks(checks, dict(self.skipped), scene.approach)


def check_grasps(
    frame: RGBDFrame,
    shape: ObjectShape,
    objects: NDArray[np.bool_],
    params: NDArray[np.float64],
    gripper: Gripper | None,
    config: CheckConfig | None = None,
) -> GraspChecks:
    """The checks of rectangles ``params`` (m, 5), frame pixels, on the object shown in ``shape``, among
    ``objects`` (every object's pixels, its own included): :class:`GraspChecker` for one batch."""
    return GraspChecker(frame, shape, objects, gripper, config).check(params)
