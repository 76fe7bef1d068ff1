"""Grasp labels from a settled scene's geometry: contact pairs → top-down grasps → Cornell rectangles (numpy only).

Per object (its closed surface in world, z up, table at z = 0): :func:`synth.antipodal.sample_contact_pairs`; pairs
whose axis is more than ``max_axis_tilt_deg`` off the table plane are dropped (no top-down gripper closes along
them). A pair is a **positive** when it is antipodal, its width lies in the gripper's range (at least the closest
pad spacing, at most the widest less ``min_clearance_m``), its closing axis passes within ``max_lever_m`` of the
object's centre of mass (when set: :func:`lever_arms`) and its grasp, open to the label's opening, is collision-free
(:func:`synth.collision.check_grasps`); every other pair is a **negative** (the contacts slip, the object does not
fit or swings out, or the hand collides), except one within ``negative_clearance_m`` of any positive pair whose
axis is within ``separation_angle_deg`` of its own: that rectangle works closed at another height, and two labels a
rectangle metric cannot tell apart must not disagree.
Positives are kept best first (by the larger of their contacts' angles off their normals), taking turns among the
objects; negatives in a random order.

Rectangle of a pair, Cornell's convention (``app/core/rectangles.py``): centre the projected midpoint of the
contacts; angle that of the projected closing axis (c₁ → c₂), in [−π/2, π/2); opening ``min(width + margin_m,
max_opening)`` and jaw ``jaw_m`` metres turned into pixels at z_ref — the median rendered z along the image segment
between the contacts (what the service reads a rectangle's size at: ``rectangle_size_m`` in
``app/core/features/geometry.py`` is the exact inverse). Kept only when all four corners lie inside the frame and
nothing of another object stands between the camera and the grasp centre. Kept labels of one kind are spread out:
none within ``min_separation_m`` (centres, metres) of another with an axis within ``separation_angle_deg``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.typing import NDArray

from synth.antipodal import ContactPairs, sample_contact_pairs
from synth.camera import Camera
from synth.collision import FREE, REASONS, GripperGeometry, check_grasps, grasp_frames
from synth.meshes import TriMesh
from synth.raycast import segments_blocked

#: The robot policies labels can be made for (:attr:`LabelSettings.executor`).
EXECUTORS = (None, "top_down")


@dataclass(frozen=True)
class LabelSettings:
    """How pairs are sampled, judged, turned into rectangles and thinned (see the module docstring); metres,
    degrees."""

    samples_per_object: int = 600
    cone_half_angle_deg: float = 15.0
    max_axis_tilt_deg: float = 20.0
    jaw_m: float = 0.03
    margin_m: float = 0.02
    min_clearance_m: float = 0.004
    collision_points: int = 3000
    max_positives: int = 12
    max_negatives: int = 12
    min_separation_m: float = 0.01
    separation_angle_deg: float = 20.0
    negative_clearance_m: float = 0.015
    #: A robot's grasping policy to label for (``None``: any height, open to the label's opening; ``"top_down"``:
    #: :func:`executor_band`): the simulated Baxter's, which comes down fully open and closes ``close_below_top_m``
    #: under the object's top near the grasp, never nearer the table than ``tip_above_table_m``.
    executor: str | None = None
    close_below_top_m: float = 0.025
    tip_above_table_m: float = 0.012
    pad_height_m: float = 0.02
    top_radius_m: float = 0.02
    #: Longest lever, metres, from the closing axis to the object's centre of mass (``None``: not judged). Gravity
    #: turns an object about the closing axis with that lever, and only the pads' small contact patches resist it:
    #: a long object held far from its middle swings out of the fingers as it is lifted.
    max_lever_m: float | None = None
    #: How far (metres) above the top-down executor's fingertips a pair must lie: a contact at the pads' very end is
    #: held by their edge, and a low, round object rolls out from under it. 0: anywhere on the pads.
    pad_edge_margin_m: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 < self.jaw_m <= 0.5:
            raise ValueError(f"jaw_m must be in (0, 0.5] metres, got {self.jaw_m}")
        if not 0.0 <= self.margin_m <= 0.5:
            raise ValueError(f"margin_m must be in [0, 0.5] metres, got {self.margin_m}")
        if self.samples_per_object < 1 or self.max_positives < 0 or self.max_negatives < 0:
            raise ValueError("samples_per_object must be positive and the label caps not negative")
        if self.max_lever_m is not None and not 0.0 < self.max_lever_m <= 1.0:
            raise ValueError(f"max_lever_m must be in (0, 1] metres or None, got {self.max_lever_m}")
        if not 0.0 <= self.pad_edge_margin_m < self.pad_height_m:
            raise ValueError(f"pad_edge_margin_m must be in [0, pad_height_m) metres, got {self.pad_edge_margin_m}")
        if self.executor not in EXECUTORS:
            raise ValueError(f"executor must be one of {EXECUTORS}, got {self.executor!r}")

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


@dataclass(frozen=True)
class Labels:
    """A frame's rectangles, (n, 5) and (m, 5) of ``[x, y, angle, opening_px, jaw_px]`` (pixels, radians), how
    many pairs went where (``counts``), and each rectangle's grasp in the world (``positive_grasps``,
    ``negative_grasps``: (n, 7) and (m, 7) rows of the contacts' midpoint (3), the closing axis c₁ → c₂ (3, unit)
    and the contacts' width, metres; z up, the table at z = 0), row for row: what a physics trial executes."""

    positives: NDArray[np.float64]
    negatives: NDArray[np.float64]
    counts: dict[str, int] = field(default_factory=dict)
    positive_grasps: NDArray[np.float64] = field(default_factory=lambda: np.empty((0, 7)))
    negative_grasps: NDArray[np.float64] = field(default_factory=lambda: np.empty((0, 7)))


def normalise_angle(angle: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angles (radians) onto [−π/2, π/2), the range of an undirected axis."""
    wrapped = np.mod(np.asarray(angle, dtype=np.float64) + math.pi / 2, math.pi) - math.pi / 2
    return np.where(wrapped >= math.pi / 2, wrapped - math.pi, wrapped)


def corners(params: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n, 4, 2) vertices in (x, y) pixels of rectangles (n, 5), Cornell order: v0→v1 along the closing axis, v1→v2
    along the jaw (the same arithmetic as ``app.core.rectangles.corners_many``)."""
    p = np.asarray(params, dtype=np.float64).reshape(-1, 5)
    cos, sin = np.cos(p[:, 2]), np.sin(p[:, 2])
    closing = np.stack([cos, sin], axis=1) * (0.5 * p[:, 3])[:, None]
    jaw = np.stack([-sin, cos], axis=1) * (0.5 * p[:, 4])[:, None]
    centre = p[:, :2]
    return np.stack([centre - closing - jaw, centre + closing - jaw, centre + closing + jaw, centre - closing + jaw], 1)


def rectangles(
    pairs: ContactPairs, opening_m: NDArray[np.float64], jaw_m: float, camera: Camera, depth_z: NDArray[np.floating]
) -> NDArray[np.float64]:
    """(n, 5) rectangles of ``pairs`` seen by ``camera``, sizes at z_ref read from the clean render ``depth_z``."""
    ends = camera.project(np.concatenate([pairs.c1, pairs.c2]))
    n = len(pairs)
    p1, p2 = ends[:n], ends[n:]
    centre = camera.project(pairs.centre)
    angle = np.arctan2(p2[:, 1] - p1[:, 1], p2[:, 0] - p1[:, 0])
    steps = np.linspace(0.0, 1.0, 9)[None, :, None]
    samples = p1[:, None, :2] + steps * (p2[:, None, :2] - p1[:, None, :2])
    cols = np.clip(np.rint(samples[..., 0]).astype(np.int64), 0, depth_z.shape[1] - 1)
    rows = np.clip(np.rint(samples[..., 1]).astype(np.int64), 0, depth_z.shape[0] - 1)
    seen = np.asarray(depth_z, dtype=np.float64)[rows, cols]
    seen = np.where(np.isfinite(seen) & (seen > 0), seen, np.nan)
    has = np.isfinite(seen).any(axis=1)
    z_ref = centre[:, 2].copy()
    if has.any():
        z_ref[has] = np.nanmedian(seen[has], axis=1)
    cos, sin = np.cos(angle), np.sin(angle)
    opening_px = opening_m / (z_ref * np.hypot(cos / camera.fx, sin / camera.fy))
    jaw_px = jaw_m / (z_ref * np.hypot(sin / camera.fx, cos / camera.fy))
    return np.column_stack([centre[:, 0], centre[:, 1], normalise_angle(angle), opening_px, jaw_px])


def executor_band(
    centres: NDArray[np.float64], surface_points: NDArray[np.float64], settings: LabelSettings
) -> NDArray[np.bool_]:
    """Whether each pair's midpoint (n, 3, world, table z = 0) lies where a top-down executor's pads close: from its
    fingertips, ``close_below_top_m`` under the highest of the object's ``surface_points`` within ``top_radius_m``
    (horizontally) of the midpoint but never under ``tip_above_table_m``, up ``pad_height_m``. Such a robot closes
    there whatever the pair's own height, so a pair elsewhere says nothing of its grasp. A pair within
    ``pad_edge_margin_m`` of the fingertips is left out too: only the pads' edge would hold it."""
    gap = np.linalg.norm(centres[:, None, :2] - surface_points[None, :, :2], axis=2)
    heights = np.where(gap <= settings.top_radius_m, surface_points[None, :, 2], -np.inf).max(axis=1)
    heights = np.where(np.isfinite(heights), heights, centres[:, 2])
    tip = np.maximum(heights - settings.close_below_top_m, settings.tip_above_table_m)
    return (centres[:, 2] >= tip + settings.pad_edge_margin_m) & (centres[:, 2] <= tip + settings.pad_height_m)


def lever_arms(pairs: ContactPairs, centre_of_mass: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each pair's lever (n,), metres: gravity's torque about its closing axis (through the contacts' midpoint) over
    the object's weight, ``|(a × (c_m − p))·ẑ|`` (world, z up); zero for a pair whose axis is vertical."""
    r = np.asarray(centre_of_mass, dtype=np.float64)[None, :] - pairs.centre
    return np.abs(pairs.axis[:, 0] * r[:, 1] - pairs.axis[:, 1] * r[:, 0])


def _spread(
    centres: NDArray[np.float64], axes: NDArray[np.float64], order: NDArray[np.int64], cap: int, settings: LabelSettings
) -> list[int]:
    """Indices from ``order``, greedily, none too near an earlier kept one (see the module docstring)."""
    kept: list[int] = []
    cos_limit = math.cos(math.radians(settings.separation_angle_deg))
    for i in order:
        if len(kept) >= cap:
            break
        if kept:
            near = np.linalg.norm(centres[kept] - centres[i], axis=1) < settings.min_separation_m
            alike = np.abs(axes[kept] @ axes[i]) > cos_limit
            if (near & alike).any():
                continue
        kept.append(int(i))
    return kept


def label_scene(
    surfaces: list[TriMesh],
    camera: Camera,
    depth_z: NDArray[np.floating],
    gripper: GripperGeometry,
    settings: LabelSettings,
    rng: np.random.Generator,
) -> Labels:
    """The frame's labels (see the module docstring): ``surfaces`` the objects' closed meshes in world (z up, table
    at z = 0), ``depth_z`` the clean rendered camera z (H, W) of ``camera``."""
    counts = {k: 0 for k in ("pairs", "tilted", "antipodal", "too_narrow", "too_wide", "occluded", "outside_frame")}
    counts.update({f"collision_{name}": 0 for code, name in REASONS.items() if code != FREE})
    cone = math.radians(settings.cone_half_angle_deg)
    points = [s.sample_surface(rng, settings.collision_points)[0] for s in surfaces]
    all_pos, all_neg = [], []
    good_centres, good_axes = [], []  # every positive pair, seen or not: a negative must not sit on one
    for index, surface in enumerate(surfaces):
        pairs = sample_contact_pairs(surface, rng, samples=settings.samples_per_object, cone_half_angle_rad=cone)
        counts["pairs"] += len(pairs)
        level = np.abs(pairs.axis[:, 2]) <= math.sin(math.radians(settings.max_axis_tilt_deg))
        counts["tilted"] += int((~level).sum())
        pairs = pairs.subset(level)
        if settings.executor == "top_down" and len(pairs):
            band = executor_band(pairs.centre, points[index], settings)
            counts["off_executor_height"] = counts.get("off_executor_height", 0) + int((~band).sum())
            pairs = pairs.subset(band)
        if not len(pairs):
            continue
        narrow = pairs.width < gripper.min_opening_m
        wide = pairs.width > gripper.max_opening_m - settings.min_clearance_m
        counts["antipodal"] += int(pairs.antipodal.sum())
        counts["too_narrow"] += int((pairs.antipodal & narrow).sum())
        counts["too_wide"] += int((pairs.antipodal & wide).sum())
        levered = np.zeros(len(pairs), dtype=bool)
        if settings.max_lever_m is not None:
            levered = lever_arms(pairs, surface.volume_centroid) > settings.max_lever_m
            counts["lever_too_long"] = counts.get("lever_too_long", 0) + int((pairs.antipodal & levered).sum())
        opening = np.minimum(pairs.width + settings.margin_m, gripper.max_opening_m)
        # The fingers come down as wide as the executor opens them: a top-down robot's fully open.
        approach = np.full(len(pairs), gripper.max_opening_m) if settings.executor == "top_down" else opening
        candidate = pairs.antipodal & ~narrow & ~wide & ~levered
        reason = np.full(len(pairs), FREE)
        if candidate.any():
            frames = grasp_frames(pairs.c1[candidate], pairs.c2[candidate])
            others = [p for k, p in enumerate(points) if k != index]
            other_points = np.concatenate(others) if others else np.empty((0, 3))
            reason[candidate] = check_grasps(
                frames, pairs.width[candidate], approach[candidate], gripper, points[index], other_points, 0.0
            )
        for code, name in REASONS.items():
            if code != FREE:
                counts[f"collision_{name}"] += int((reason == code).sum())
        positive = candidate & (reason == FREE)
        good_centres.append(pairs.centre[positive])
        good_axes.append(pairs.axis[positive])
        params = rectangles(pairs, opening, settings.jaw_m, camera, depth_z)
        inside = np.all(
            (corners(params) >= 0) & (corners(params) <= [camera.width - 1, camera.height - 1]), axis=(1, 2)
        )
        counts["outside_frame"] += int((~inside).sum())
        others_mesh = [s.triangles for k, s in enumerate(surfaces) if k != index]
        visible = inside.copy()
        if others_mesh and inside.any():
            starts = np.repeat(camera.position[None, :], int(inside.sum()), axis=0)
            visible[inside] = ~segments_blocked(starts, pairs.centre[inside], np.concatenate(others_mesh))
        counts["occluded"] += int((inside & ~visible).sum())
        quality = np.maximum(pairs.angle1, pairs.angle2)  # the worse contact's angle off its normal: lower is better
        for mask, store in ((positive & visible, all_pos), (~positive & visible, all_neg)):
            chosen = np.flatnonzero(mask)
            for rank, i in enumerate(chosen[np.argsort(quality[chosen], kind="stable")]):
                grasp = np.concatenate([pairs.centre[i], pairs.axis[i], [pairs.width[i]]])
                store.append(((rank, float(quality[i])), pairs.centre[i], pairs.axis[i], params[i], grasp))
    # Each object's best first, then each one's second best, …: the cap is shared among the objects.
    pos_order = np.array(sorted(range(len(all_pos)), key=lambda i: all_pos[i][0]), dtype=np.int64)
    pos_centres = np.array([entry[1] for entry in all_pos]).reshape(-1, 3)
    pos_axes = np.array([entry[2] for entry in all_pos]).reshape(-1, 3)
    kept_pos = _spread(pos_centres, pos_axes, pos_order, settings.max_positives, settings)
    neg_centres = np.array([entry[1] for entry in all_neg]).reshape(-1, 3)
    neg_axes = np.array([entry[2] for entry in all_neg]).reshape(-1, 3)
    clear = np.ones(len(all_neg), dtype=bool)
    good_c, good_a = np.concatenate([np.empty((0, 3)), *good_centres]), np.concatenate([np.empty((0, 3)), *good_axes])
    if len(good_c) and len(all_neg):
        cos_limit = math.cos(math.radians(settings.separation_angle_deg))
        gap = np.linalg.norm(neg_centres[:, None] - good_c[None], axis=2)
        clear = ~((gap < settings.negative_clearance_m) & (np.abs(neg_axes @ good_a.T) > cos_limit)).any(axis=1)
    neg_order = rng.permutation(len(all_neg))
    kept_neg = _spread(neg_centres, neg_axes, neg_order[clear[neg_order]], settings.max_negatives, settings)
    counts["positives"], counts["negatives"] = len(kept_pos), len(kept_neg)
    return Labels(
        positives=np.array([all_pos[i][3] for i in kept_pos]).reshape(-1, 5),
        negatives=np.array([all_neg[i][3] for i in kept_neg]).reshape(-1, 5),
        counts=counts,
        positive_grasps=np.array([all_pos[i][4] for i in kept_pos]).reshape(-1, 7),
        negative_grasps=np.array([all_neg[i][4] for i in kept_neg]).reshape(-1, 7),
    )
