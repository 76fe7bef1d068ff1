"""What a gripper closing along a rectangle's axis would hold, seen in the image: the object's run along the axis.

For each candidate rectangle (frame pixels, :mod:`app.core.rectangles`) a grid of samples is laid over its **pad
band**: ``n_along`` columns along the closing axis, from −``reach`` to +``reach`` pixels of its centre (``reach``
at least the rectangle's opening, so an object up to twice as wide as the opening is seen whole), by ``n_across``
rows across it, over the rectangle's jaw (the plate's width). Each sample reads the object's mask at its pixel
(nearest). A column holds the object when any of its samples does; gaps of one column are closed (a mask's holes).

The **run** is the contiguous stretch of object columns at the rectangle's centre, or the nearest one to it
within the rectangle's opening: the part of the object the pads would close on. From it:

* ``span_px`` — the run's length along the axis (0 when there is none: the rectangle is beside the object);
* ``shift_px`` — the run's middle along the axis: moving the rectangle's centre there **re-centres** it
  (:meth:`StripProfiles.recentred`), as a parallel gripper closing off-centre pushes the object before it holds it;
* ``antipodal_deg`` — the larger of the two angles between the closing axis and the object's outline normal at
  the run's two ends (the contacts), from the gradient of the blurred mask: 0° when the jaws meet two parallel
  sides square on, 45° across a corner; NaN where the run reaches the band's end (no edge seen there);
  ``contact_angles_rad`` the same two angles signed (what :mod:`app.core.squaring` turns and shifts by);
* ``offset_major`` / ``offset_minor`` — the re-centred centre's offset from the object's centroid along its
  principal axes (the mask's second moments), over the object's half-length along each (2 σ): 0 through the
  middle, about 1 at a tip;
* ``jaw_overlap`` — the share of the samples under the rectangle's two outer thirds (where its jaws are drawn)
  that are the object's, once re-centred: a rectangle drawn narrower than the object puts its jaws on it.

Everything here is pixels and the mask: it needs no depth nor intrinsics, so it is there for every frame (Jacquard
ships none), and it is what the learned second stage of the ranking reads (:mod:`app.core.geometric_ranking`).
The checks in metres build on the same samples (:mod:`app.core.grasp_checks`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import cached_property

import cv2
import numpy as np
from numpy.typing import NDArray

from app.core.compiled import jit

#: Columns along the axis: about one per pixel of the band's length, within these bounds.
MIN_ALONG = 32
MAX_ALONG = 192
N_ACROSS = 5
#: The mask's blur before its gradient gives the outline's normal, pixels (σ).
NORMAL_BLUR_SIGMA_PX = 1.5
#: Feature names of :meth:`StripProfiles.features`, in column order.
FEATURE_NAMES = ("span_ratio", "shift_ratio", "antipodal", "offset_major", "offset_minor", "jaw_overlap", "beside")


@dataclass(frozen=True, eq=False)
class ObjectShape:
    """An object's mask (H, W) bool, its centre (x, y) and principal axes in pixels: ``axes`` (2, 2), rows the
    unit major and minor axis; ``half_lengths`` (2,) twice the standard deviation along each (≥ 1 px). The centre
    is the mask's centroid, or the pixel of the object's top centroid where depth places it
    (:meth:`app.core.grasp_checks.GraspChecker.top_centre_px`: seen obliquely, a tall object's mask holds its
    side, and a centroid of the mask lies down that side)."""

    mask: NDArray[np.bool_]
    centroid: NDArray[np.float64]
    axes: NDArray[np.float64]
    half_lengths: NDArray[np.float64]

    @classmethod
    def of(cls, mask: NDArray[np.bool_], centre_px: NDArray[np.float64] | None = None) -> ObjectShape:
        moments = cv2.moments(mask.view(np.uint8), binaryImage=True)
        if moments["m00"] <= 0:
            raise ValueError("the object's mask is empty")
        centroid = np.array([moments["m10"], moments["m01"]]) / moments["m00"]
        if centre_px is not None:
            centroid = np.asarray(centre_px, dtype=np.float64)
        covariance = np.array([[moments["mu20"], moments["mu11"]], [moments["mu11"], moments["mu02"]]]) / moments["m00"]
        variances, vectors = np.linalg.eigh(covariance)  # ascending
        order = [1, 0]
        half = 2.0 * np.sqrt(np.maximum(variances[order], 0.0))
        return cls(mask=mask, centroid=centroid, axes=vectors[:, order].T, half_lengths=np.maximum(half, 1.0))

    def centred_at(self, centre_px: NDArray[np.float64] | None) -> ObjectShape:
        """This shape with another centre (``None``: itself), its principal axes and cached outline kept."""
        if centre_px is None:
            return self
        moved = ObjectShape(self.mask, np.asarray(centre_px, dtype=np.float64), self.axes, self.half_lengths)
        for name in ("box", "outline_normals"):
            if name in self.__dict__:
                moved.__dict__[name] = self.__dict__[name]
        return moved

    @cached_property
    def box(self) -> tuple[int, int, int, int]:
        """The mask's bounding box (x0, y0, x1, y1), pixels, x1 and y1 exclusive."""
        x, y, w, h = cv2.boundingRect(self.mask.view(np.uint8))
        return x, y, x + w, y + h

    @cached_property
    def outline_normals(self) -> tuple[int, int, NDArray[np.float32], NDArray[np.float32]]:
        """``(x0, y0, gx, gy)``: the blurred mask's negative gradient over the mask's box grown by 8 pixels (whose
        top-left pixel is (x0, y0)); it points out of the object across its outline."""
        x0, y0, x1, y1 = self.box
        pad = 8
        x0, y0 = max(0, x0 - pad), max(0, y0 - pad)
        x1, y1 = min(self.mask.shape[1], x1 + pad), min(self.mask.shape[0], y1 + pad)
        gx, gy = _outline_normals(self.mask[y0:y1, x0:x1])
        return x0, y0, gx, gy


@dataclass(frozen=True, eq=False)
class StripProfiles:
    """The pad-band samples of ``n`` candidates and what they show (see the module docstring).

    Attributes:
        params: (n, 5) the candidates (x, y, angle, opening, jaw), frame pixels.
        along_px: (n, n_along) each column's offset along the closing axis from the rectangle's centre, pixels.
        across_px: (n, n_across) each row's offset across it.
        pixels: (n, n_across, n_along) int32 each sample's pixel as a flat index into the frame (row-major), −1
            outside it.
        on_object: (n, n_across, n_along) bool whether the sample is the object's.
        on_any: (n, n_across, n_along) bool whether the sample is any object's (this one's or another's; the same
            as ``on_object`` when no other objects are given).
        run: (n, 2) int the first and last column of the run (−1, −1 when there is none).
        span_px, shift_px, antipodal_deg: (n,) as the module docstring says.
        contact_angles_rad: (n, 2) the signed angle from the closing axis to the outline's outward normal at the
            far contact (column 1), and to the reversed normal at the near one (column 0): radians, positive from
            the axis towards the image's +y turned with it (x right, y down); NaN where :attr:`antipodal_deg`
            has no angle at that end.
        features: (n, len(FEATURE_NAMES)) the ranking's inputs.
    """

    params: NDArray[np.float64]
    along_px: NDArray[np.float64]
    across_px: NDArray[np.float64]
    pixels: NDArray[np.int32]
    on_object: NDArray[np.bool_]
    on_any: NDArray[np.bool_]
    run: NDArray[np.intp]
    span_px: NDArray[np.float64]
    shift_px: NDArray[np.float64]
    antipodal_deg: NDArray[np.float64]
    contact_angles_rad: NDArray[np.float64]
    features: NDArray[np.float64]

    @property
    def has_run(self) -> NDArray[np.bool_]:
        """(n,) whether the rectangle has the object between its jaws."""
        return self.run[:, 0] >= 0

    def recentred(self) -> NDArray[np.float64]:
        """(n, 5) the candidates moved along their closing axis onto the run's middle (unchanged without a run)."""
        moved = self.params.copy()
        angle = self.params[:, 2]
        moved[:, 0] += self.shift_px * np.cos(angle)
        moved[:, 1] += self.shift_px * np.sin(angle)
        return moved


def _runs(on_column: NDArray[np.bool_], centre: int, limit: NDArray[np.intp]) -> NDArray[np.intp]:
    """(n, 2) the first and last column of each row's run: the one holding column ``centre``, else the nearest
    within ``limit`` (n,) columns of it; (−1, −1) when none."""
    n, width = on_column.shape
    columns = np.arange(width)
    distance = np.where(on_column, np.abs(columns - centre), width + 1)
    seed = np.argmin(distance, axis=1)
    found = distance[np.arange(n), seed] <= limit
    gaps = ~on_column
    left = np.where(gaps & (columns[None, :] < seed[:, None]), columns[None, :], -1).max(axis=1) + 1
    right = np.where(gaps & (columns[None, :] > seed[:, None]), columns[None, :], width).min(axis=1) - 1
    return np.where(found[:, None], np.stack([left, right], axis=1), -1)


@jit
def _band_pixels(params, reach, n_along, n_across, height, width):  # pragma: no cover - compiled
    """(n, n_across, n_along) int32 flat pixel index of each band sample (nearest pixel), −1 outside the frame.
    Compiled: the same in numpy took five whole-array passes over the samples, half of the profile's time."""
    n = params.shape[0]
    out = np.empty((n, n_across, n_along), np.int32)
    for i in range(n):
        cos, sin = np.cos(params[i, 2]), np.sin(params[i, 2])
        for a in range(n_across):
            t = params[i, 4] * (a / (n_across - 1) - 0.5)
            for k in range(n_along):
                s = reach[i] * (2.0 * k / (n_along - 1) - 1.0)
                x = np.rint(params[i, 0] + s * cos - t * sin)
                y = np.rint(params[i, 1] + s * sin + t * cos)
                if 0 <= x < width and 0 <= y < height:
                    out[i, a, k] = np.int32(y) * width + np.int32(x)
                else:
                    out[i, a, k] = -1
    return out


def _outline_normals(mask: NDArray[np.bool_]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """The blurred mask's negative gradient (x, y) per pixel: it points out of the object across its outline."""
    blurred = cv2.GaussianBlur(mask.view(np.uint8).astype(np.float32), (0, 0), NORMAL_BLUR_SIGMA_PX)
    return -cv2.Sobel(blurred, cv2.CV_32F, 1, 0, ksize=3), -cv2.Sobel(blurred, cv2.CV_32F, 0, 1, ksize=3)


def columns_along(reach_px: NDArray[np.float64]) -> int:
    """The columns along the axis for rectangles reaching ``reach_px`` (n,) pixels each way: about one a pixel of
    the longest band, within :data:`MIN_ALONG`..:data:`MAX_ALONG`, odd (a column at the centre)."""
    n_along = int(np.clip(math.ceil(2 * float(np.max(reach_px, initial=1.0))) + 1, MIN_ALONG, MAX_ALONG))
    return n_along + 1 - n_along % 2


def join_profiles(parts: list[tuple[NDArray[np.intp], StripProfiles]], n: int) -> StripProfiles:
    """One :class:`StripProfiles` of ``n`` rows from ``parts``: (rows, profiles of those rows), the rows of all the
    parts together each of 0..n−1 once, every part sampled with the same ``n_along``."""
    first = parts[0][1]
    joined = {}
    for name in (field.name for field in fields(StripProfiles)):
        template = getattr(first, name)
        out = np.empty((n, *template.shape[1:]), dtype=template.dtype)
        covered = np.zeros(n, dtype=bool)
        for rows, part in parts:
            values = getattr(part, name)
            if values.shape[1:] != template.shape[1:]:
                raise ValueError(f"{name}: parts sampled differently ({values.shape[1:]} against {template.shape[1:]})")
            out[rows] = values
            covered[rows] = True
        if not covered.all():
            raise ValueError(f"the parts cover {int(covered.sum())} of {n} rows")
        joined[name] = out
    return StripProfiles(**joined)


def strip_profiles(
    shape: ObjectShape,
    params: NDArray[np.float64],
    reach_px: NDArray[np.float64] | None = None,
    objects: NDArray[np.bool_] | None = None,
    n_along: int | None = None,
) -> StripProfiles:
    """The pad-band profiles of ``params`` (n, 5) over the object ``shape`` (frame pixels); ``reach_px`` (n,): how
    far along the axis to look from each centre (default, and at least, the rectangle's opening); ``objects``:
    every object's pixels, for :attr:`StripProfiles.on_any`; ``n_along``: the columns along the axis (odd; default
    :func:`columns_along` of the reach), for profiles of several shapes to be joined row by row
    (:func:`join_profiles`)."""
    params = np.asarray(params, dtype=np.float64).reshape(-1, 5)
    n = params.shape[0]
    h, w = shape.mask.shape
    reach = params[:, 3].copy() if reach_px is None else np.maximum(np.asarray(reach_px, np.float64), params[:, 3])
    if n_along is None:
        n_along = columns_along(reach)
    elif n_along < 3 or n_along % 2 == 0:
        raise ValueError(f"n_along must be odd and at least 3, got {n_along}")
    unit = np.linspace(-1.0, 1.0, n_along)
    along = reach[:, None] * unit[None, :]
    across = params[:, 4:5] * np.linspace(-0.5, 0.5, N_ACROSS)[None, :]
    pixels = _band_pixels(params, reach, n_along, N_ACROSS, h, w)
    on_object = shape.mask.ravel()[np.maximum(pixels, 0)] & (pixels >= 0)
    on_any = on_object if objects is None else on_object | (objects.ravel()[np.maximum(pixels, 0)] & (pixels >= 0))
    on_column = on_object.any(axis=1)
    closed = on_column.copy()  # one-column gaps closed
    closed[:, 1:-1] |= on_column[:, :-2] & on_column[:, 2:]
    step = reach * 2.0 / (n_along - 1)
    centre = n_along // 2
    within_opening = np.floor(params[:, 3] / 2.0 / step).astype(np.intp)
    run = _runs(closed, centre, within_opening)
    has_run = run[:, 0] >= 0
    rows = np.arange(n)
    first, last = along[rows, np.maximum(run[:, 0], 0)], along[rows, np.maximum(run[:, 1], 0)]
    span = np.where(has_run, last - first + step, 0.0)
    shift = np.where(has_run, (first + last) / 2.0, 0.0)
    antipodal, contact_angles = _contact_angles(shape, params, first - step / 2, last + step / 2, run, n_along, has_run)
    features = _features(shape, params, shift, span, antipodal, on_object, along, has_run)
    return StripProfiles(
        params=params,
        along_px=along,
        across_px=across,
        pixels=pixels,
        on_object=on_object,
        on_any=on_any,
        run=run,
        span_px=span,
        shift_px=shift,
        antipodal_deg=antipodal,
        contact_angles_rad=contact_angles,
        features=features,
    )


def _contact_angles(
    shape: ObjectShape,
    params: NDArray[np.float64],
    low_px: NDArray[np.float64],
    high_px: NDArray[np.float64],
    run: NDArray[np.intp],
    n_along: int,
    has_run: NDArray[np.bool_],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(antipodal_deg, contact_angles_rad)``: (n,) the larger unsigned angle between the closing axis and the
    outline's outward normal at the run's two ends (NaN where an end is the band's own, or the outline is flat
    there, at both), and (n, 2) the two signed angles (see :class:`StripProfiles`)."""
    x0, y0, gx, gy = shape.outline_normals
    y1, x1 = y0 + gx.shape[0], x0 + gx.shape[1]
    axis = np.stack([np.cos(params[:, 2]), np.sin(params[:, 2])], axis=1)
    unsigned, signed = [], []
    for offset, sign, end in ((low_px, -1.0, run[:, 0] <= 0), (high_px, 1.0, run[:, 1] >= n_along - 1)):
        cx = np.rint(params[:, 0] + offset * axis[:, 0]).astype(np.intp) - x0
        cy = np.rint(params[:, 1] + offset * axis[:, 1]).astype(np.intp) - y0
        usable = (cx >= 0) & (cx < x1 - x0) & (cy >= 0) & (cy < y1 - y0) & has_run & ~end
        cx, cy = np.clip(cx, 0, x1 - x0 - 1), np.clip(cy, 0, y1 - y0 - 1)
        normal = np.stack([gx[cy, cx], gy[cy, cx]], axis=1).astype(np.float64)
        length = np.linalg.norm(normal, axis=1)
        usable &= length > 1e-3
        towards = sign * (normal * axis).sum(axis=1)  # the normal (reversed at the near end) along the axis
        cosine = np.clip(towards / np.where(length > 0, length, 1.0), -1.0, 1.0)
        unsigned.append(np.where(usable, np.degrees(np.arccos(cosine)), np.nan))
        turned = sign * (axis[:, 0] * normal[:, 1] - axis[:, 1] * normal[:, 0])
        signed.append(np.where(usable, np.arctan2(turned, towards), np.nan))
    both = np.stack(unsigned, axis=1)
    worst = np.where(np.isnan(both).all(axis=1), np.nan, np.nanmax(np.where(np.isnan(both), -1.0, both), axis=1))
    return np.where(worst < 0, np.nan, worst), np.stack(signed, axis=1)


def _features(
    shape: ObjectShape,
    params: NDArray[np.float64],
    shift: NDArray[np.float64],
    span: NDArray[np.float64],
    antipodal: NDArray[np.float64],
    on_object: NDArray[np.bool_],
    along: NDArray[np.float64],
    has_run: NDArray[np.bool_],
) -> NDArray[np.float64]:
    """(n, len(FEATURE_NAMES)): each a ratio or an angle over 90°, bounded, with neutral values where undefined."""
    opening = params[:, 3]
    angle = params[:, 2]
    centre = params[:, :2] + shift[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    offset = (centre - shape.centroid) @ shape.axes.T / shape.half_lengths
    # The jaws as drawn, once re-centred: the outer thirds of the opening around the run's middle.
    relative = np.abs(along - shift[:, None])
    jaws = (relative >= opening[:, None] / 6.0) & (relative <= opening[:, None] / 2.0)
    jaw_samples = np.broadcast_to(jaws[:, None, :], on_object.shape)
    overlap = (on_object & jaw_samples).sum(axis=(1, 2)) / np.maximum(jaw_samples.sum(axis=(1, 2)), 1)
    return np.stack(
        [
            np.clip(span / opening, 0.0, 2.0),
            np.clip(np.abs(shift) / opening, 0.0, 1.0),
            np.nan_to_num(antipodal / 90.0, nan=0.5),
            np.clip(np.abs(offset[:, 0]), 0.0, 2.0),
            np.clip(np.abs(offset[:, 1]), 0.0, 2.0),
            overlap,
            (~has_run).astype(np.float64),
        ],
        axis=1,
    )
