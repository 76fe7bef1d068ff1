"""Where the objects are: foreground masks, from the user, a background image, the depth, or the colour.

In order of preference:

1. **user mask / ROI** — taken as given (one object);
2. **background image** (the empty scene, as the thesis had): OpenCV's MOG2 Gaussian-mixture background model
   learns the background frame, and the frame's pixels it rejects are foreground (the thesis used a mixture with
   K = 5; MOG2 adapts the number of components per pixel up to ``nmixtures`` = 5);
3. **depth and colour** (what real users have), on the **support surface** (:mod:`app.core.support`): only pixels
   inside the table's outline count, never what lies beyond its edge. Inside it, a pixel is foreground when it
   stands more than ``RELIEF_THRESHOLD_M`` out of its ``FOREGROUND_WINDOW_PX``² neighbourhood's mean depth
   (:func:`app.core.features.cloud_cues.relief_map`; a window mean cancels a tilted or curved table), or differs by
   more than ``COLOUR_THRESHOLD`` in colour from the local mean colour, or — for thin, low, pale objects that
   neither cue sees — by more than the table's own colour noise allows from the local colour *of the table*
   (:func:`table_contrast`);
4. **colour** alone for an RGB-only frame.

The automatic masks are found on every second pixel of a 640 × 480 frame, every third of a 1024 × 1024 one
(``working_step``: a mask needs no more, and the window filters cost a quarter or a ninth), and cleaned the same
way: an opening removes specks; components touching the image border are dropped (on Cornell those are the wall,
the floor and the table's edge, never the object) and so are those under ``MIN_AREA_PX`` — but first, with
``border_pieces`` (off by default), such a component on the depth + colour path gives up the pieces a depth edge
parts from the border (an object that has run into the wall's rim, :func:`_border_pieces`). The depth-only cues
(what stands out of the depth, the support surface) are :mod:`app.core.depth_cues`'s. The **primary object** is the
component with the best area × centrality, with the components of at least a fifth of its area next to it (their
boxes within ``NEAR_GAP`` of the image diagonal); every other component of at least ``MIN_OBJECT_SHARE`` of the
primary's area is another object (``Foreground.labels``: 1 for the primary, 2, 3 … for the others, largest first).
An empty result raises :class:`NoObjectFound`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from app.core.depth_cues import (
    FOREGROUND_WINDOW_PX,
    SCALE,
    DepthCues,
    depth_cues,
    every,
    local_mean,
    working_step,
)
from app.core.features.maps import Region
from app.core.rgbd import RGBDFrame
from app.errors import NoObjectFound

ForegroundSource = Literal["mask", "roi", "background", "depth+colour", "colour"]
COLOUR_THRESHOLD = 40.0
COLOUR_WINDOW_PX = 61
MIN_AREA_PX = 150
MIN_OBJECT_SHARE = 0.2
NEAR_GAP = 0.03
RING_PX = 3
CONTRAST_PASSES = 2
#: Every how many table pixels enter the median and spread of the colour difference (they need no more).
STATISTICS_STEP = 7
MIN_RING_TABLE = 0.8


@dataclass(frozen=True)
class ForegroundConfig:
    """Which cues the automatic depth + colour foreground uses (see the module docstring).

    Attributes:
        support_outline: keep only what lies inside the support surface's outline.
        table_contrast: add the pixels that differ from the table's local colour by more than ``contrast_mads``
            times the table's own median absolute deviation of that difference, and at least ``min_contrast``
            (RGB units, 0–441).
        border_pieces: before the components touching the image border are dropped, free the pieces of them that
            a depth edge parts from the border (:func:`_border_pieces`; needs the support surface). Off by default:
            it finds the box of Cornell's pcd0145, but the recipe trained with it got fewer development images right
            in the object-wise CV (``reports/studies/README.md``, runs ``bp_*``).
    """

    support_outline: bool = True
    table_contrast: bool = True
    contrast_mads: float = 8.0
    min_contrast: float = 18.0
    border_pieces: bool = False

    def fingerprint_text(self) -> str:
        """Its ``repr`` without the options added since models recorded their cues, where they are off: a model
        trained as before they existed keeps its fingerprint (:meth:`GraspModel.fingerprint`)."""
        shown = {k: v for k, v in vars(self).items() if not (k in _ADDED_OFF and v == _ADDED_OFF[k])}
        return f"ForegroundConfig({', '.join(f'{k}={v!r}' for k, v in shown.items())})"


#: Options added after models began to record their cues, with the value that does what the code did before them.
_ADDED_OFF: dict[str, object] = {"border_pieces": False}

#: The foreground as it was before the support surface (for the thesis configuration and comparisons).
LEGACY_FOREGROUND = ForegroundConfig(support_outline=False, table_contrast=False)


@dataclass(frozen=True, eq=False)
class Foreground:
    """The primary object's pixels (H, W) bool, their bounding :class:`Region`, and how they were found;
    ``objects`` marks every object-like component (the one searched and the others), for context features;
    ``labels`` (H, W) int32 numbers the objects (0: none, 1: the primary, 2 … the others, largest first)."""

    mask: NDArray[np.bool_]
    region: Region
    source: ForegroundSource
    objects: NDArray[np.bool_]
    labels: NDArray[np.int32] | None = field(default=None)

    @property
    def n_objects(self) -> int:
        """How many objects were found (1 for a user mask or ROI)."""
        return 1 if self.labels is None else int(self.labels.max())

    def object_mask(self, label: int) -> NDArray[np.bool_]:
        """The pixels of object ``label`` (1 = the primary)."""
        if label == 1 or self.labels is None:
            return self.mask
        return self.labels == label

    def relabelled(self, labels: NDArray[np.int32]) -> Foreground:
        """The same objects' pixels numbered anew (``labels`` (H, W): 0 none, 1 the primary, 2 … the others; within
        :attr:`objects`), e.g. one object split into two (:mod:`app.core.touching`)."""
        if labels.shape != self.mask.shape or bool(((labels > 0) & ~self.objects).any()):
            raise ValueError("new labels must number pixels of the same objects, in a frame of the same shape")
        mask = labels == 1
        x, y, width, height = cv2.boundingRect(mask.view(np.uint8))
        if width == 0:
            raise NoObjectFound("the new labels have no primary object")
        region = Region.around(np.array([[x, y], [x + width - 1, y + height - 1]]), mask.shape, margin_px=0)
        return Foreground(mask=mask, region=region, source=self.source, objects=self.objects, labels=labels)

    def for_object(self, label: int) -> Foreground:
        """This foreground with object ``label`` as its primary object (its mask and bounding region)."""
        if label == 1:
            return self
        mask = self.object_mask(label)
        x, y, width, height = cv2.boundingRect(mask.view(np.uint8))
        if width == 0:
            raise NoObjectFound(f"object {label} has no pixels")
        region = Region.around(np.array([[x, y], [x + width - 1, y + height - 1]]), mask.shape, margin_px=0)
        return Foreground(mask=mask, region=region, source=self.source, objects=self.objects, labels=self.labels)


def _border_pieces(
    raw: NDArray[np.bool_],
    smooth: NDArray[np.bool_],
    min_area_px: float,
    components: tuple[NDArray[np.int32], NDArray[np.int32]] | None = None,
) -> NDArray[np.bool_]:
    """``raw`` with the pieces of its border-touching components that a depth edge parts from the border set apart
    (``raw`` itself when there are none).

    A component touching the image border is dropped as clutter (:func:`_clean`), and with it anything it has run
    into: a box standing in front of Cornell's white board merges with the board's raised rim, which reaches the top
    of the image. Cut along the depth edges (the pixels that are not ``smooth``), such a component falls into pieces;
    each piece of at least ``min_area_px`` that no longer touches the border is grown back over the cut (two pixels)
    and kept a pixel apart from the rest, so that it is a component of its own. Components clear of the border are
    untouched. ``components``: the labels and stats of ``raw`` after :func:`_clean`'s opening, when found already."""
    if components is None:
        opened = cv2.morphologyEx(raw.view(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        components = cv2.connectedComponentsWithStats(opened, connectivity=8)[1:3]
    labels, stats = components
    h, w = raw.shape
    at_border = _touches_border(stats, h, w)
    at_border[0] = False
    if not at_border.any():
        return raw
    # (Comparisons with the few border labels, and the pieces' border and areas from their labels: a gather over
    # the image and OpenCV's statistics each cost several times as much, on every frame that has a border component.)
    border_labels = np.flatnonzero(at_border)
    clutter = labels == border_labels[0] if border_labels.size == 1 else np.isin(labels, border_labels)
    pieces = cv2.morphologyEx((clutter & smooth).view(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    count, piece_labels = cv2.connectedComponents(pieces, connectivity=8)
    on_border = np.zeros(count, dtype=bool)
    for edge in (piece_labels[0], piece_labels[-1], piece_labels[:, 0], piece_labels[:, -1]):
        on_border[edge] = True
    on_border[0] = True  # (the background)
    if on_border.all():
        return raw  # every piece still touches the border
    freed = ~on_border & (np.bincount(piece_labels.ravel(), minlength=count) >= min_area_px)
    if not freed.any():
        return raw
    kernel = np.ones((3, 3), np.uint8)
    free = freed[piece_labels]
    for _ in range(2):
        free |= cv2.dilate(free.view(np.uint8), kernel).view(bool) & clutter
    rest = clutter & ~cv2.dilate(free.view(np.uint8), kernel).view(bool)
    return (raw & ~clutter) | free | rest


def _touches_border(stats: NDArray[np.int32], h: int, w: int) -> NDArray[np.bool_]:
    """Per component of ``cv2.connectedComponentsWithStats``'s ``stats``: whether its box touches the image border."""
    x0, y0 = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
    x1, y1 = x0 + stats[:, cv2.CC_STAT_WIDTH], y0 + stats[:, cv2.CC_STAT_HEIGHT]
    return (x0 == 0) | (y0 == 0) | (x1 == w) | (y1 == h)


def _clean(
    raw: NDArray[np.bool_], min_area_px: float = MIN_AREA_PX, smooth: NDArray[np.bool_] | None = None
) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.int32]]:
    """Opening, then (the primary object's components, every candidate object's components, object labels) — see
    the module docstring; with ``smooth`` (the depth's smooth pixels), border-touching components give up the
    pieces a depth edge parts from the border first (:func:`_border_pieces`)."""
    opened = cv2.morphologyEx(raw.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(opened, connectivity=8)
    if smooth is not None and n > 1:
        freed = _border_pieces(raw, smooth, min_area_px, (labels, stats))
        if freed is not raw:  # (rarely: what the pieces change is found again)
            opened = cv2.morphologyEx(freed.view(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
            n, labels, stats, centroids = cv2.connectedComponentsWithStats(opened, connectivity=8)
    empty = np.zeros(raw.shape, dtype=bool)
    if n <= 1:
        return empty, empty, np.zeros(raw.shape, np.int32)
    h, w = raw.shape
    areas = stats[1:, cv2.CC_STAT_AREA].astype(np.float64)
    x0, y0 = stats[1:, cv2.CC_STAT_LEFT], stats[1:, cv2.CC_STAT_TOP]
    x1, y1 = x0 + stats[1:, cv2.CC_STAT_WIDTH], y0 + stats[1:, cv2.CC_STAT_HEIGHT]
    candidate = (areas >= min_area_px) & ~_touches_border(stats[1:], h, w)
    if not candidate.any():
        return empty, empty, np.zeros(raw.shape, np.int32)
    # The object: the component with the best area × centrality (objects are placed in view, clutter lies at
    # the edges), then the others of at least a fifth of its area whose boxes come within NEAR_GAP of the image
    # diagonal of its box (a handle, the far side of a cup); farther ones are other objects.
    centres = centroids[1:]
    diagonal = float(np.hypot(h, w))
    off_centre = np.hypot(centres[:, 0] - (w - 1) / 2, centres[:, 1] - (h - 1) / 2) / diagonal
    merit = np.where(candidate, areas * np.exp(-((off_centre / 0.25) ** 2)), -1.0)
    best = int(np.argmax(merit))
    gap = np.maximum(np.maximum(x0[best] - x1, x0 - x1[best]), np.maximum(y0[best] - y1, y0 - y1[best]))
    near = gap <= NEAR_GAP * diagonal
    keep = candidate & near & (areas >= 0.2 * areas[best])
    keep[best] = True
    # Other objects: the remaining candidates of at least MIN_OBJECT_SHARE of the primary's area, largest first.
    others = np.flatnonzero(candidate & ~keep & (areas >= MIN_OBJECT_SHARE * areas[keep].sum()))
    others = others[np.argsort(-areas[others], kind="stable")]
    # One label look-up (row 0 = background): 1 the primary, 2 … the others, -1 a candidate that is neither; the
    # three results follow from it by comparisons (one gather over the image instead of three).
    table = np.zeros(n, np.int32)
    table[1:][candidate] = -1
    table[1:][keep] = 1
    table[1 + others] = np.arange(2, 2 + others.size, dtype=np.int32)
    found = table[labels]
    return found == 1, found != 0, np.maximum(found, 0)


def from_background(frame: RGBDFrame) -> NDArray[np.bool_]:
    """Raw foreground from the frame's background image (MOG2, see the module docstring)."""
    assert frame.background_rgb is not None
    model = cv2.createBackgroundSubtractorMOG2(history=2, varThreshold=32.0, detectShadows=False)
    model.apply(frame.background_rgb, learningRate=1.0)
    return model.apply(frame.rgb, learningRate=0.0) > 0


def _colour_distance(rgb: NDArray[np.uint8], background: NDArray[np.floating]) -> NDArray[np.float32]:
    """Squared RGB distance (H, W) float32 of each pixel from a background colour image."""
    difference = rgb.astype(np.float32) - background
    # Squared distance summed over the channels by cv2.transform: numpy's sum over the last axis was 3× slower.
    return cv2.transform(difference * difference, np.ones((1, 3), np.float32))


def from_colour(rgb: NDArray[np.uint8], window_px: int = COLOUR_WINDOW_PX) -> NDArray[np.bool_]:
    """Raw foreground from colour: distance (RGB units, 0–441) from the local background colour, the mean over a
    ``window_px`` window (a median is more robust to the object's own pixels but cost 4× as much, for one more
    Cornell image of 70 with all its grasps inside the foreground box)."""
    background = cv2.blur(rgb, (window_px | 1, window_px | 1))
    difference = cv2.absdiff(rgb, background).astype(np.float32)
    squared = cv2.transform(difference * difference, np.ones((1, 3), np.float32))
    return squared > COLOUR_THRESHOLD**2


@dataclass(frozen=True, eq=False)
class TableContrast:
    """Each pixel's colour difference (RGB units, averaged over 3 × 3 pixels) from the local colour of the table,
    where the table is near enough to tell (``covered``), and the threshold the table's own spread sets."""

    distance: NDArray[np.float32]
    covered: NDArray[np.bool_]
    threshold: float

    def above(self, threshold: float) -> NDArray[np.bool_]:
        """Pixels differing by more than ``threshold`` (and by more than the table's own threshold)."""
        return (self.distance > max(threshold, self.threshold)) & self.covered


def table_contrast(
    rgb: NDArray[np.uint8], table: NDArray[np.bool_], window_px: int, config: ForegroundConfig
) -> TableContrast | None:
    """Colour difference from the local colour of ``table`` pixels (their mean over a ``window_px`` window), and
    the threshold the table's spread allows: ``contrast_mads`` median absolute deviations of the difference over
    the table, and at least ``min_contrast``. ``CONTRAST_PASSES`` passes: each leaves out of the table what the one
    before found, so that a large pale object does not pull its own background colour towards itself. ``None``
    when there is no table to compare with."""
    found = np.zeros(table.shape, dtype=bool)
    colour = rgb.astype(np.float32)
    result = None
    for _ in range(CONTRAST_PASSES):
        if result is not None and not found.any():
            break  # nothing found to leave out: another pass would repeat this one
        weight = (table & ~found).astype(np.float32)
        local, total = local_mean(colour, weight, window_px)
        covered = total > 0.05
        # Averaged over 3 × 3 pixels: a blob or a bar stands out of the table's pixel noise where single pixels
        # would not (the threshold below is the averaged difference's own spread).
        difference = colour - local
        distance = cv2.blur(cv2.sqrt(cv2.transform(difference * difference, np.ones((1, 3), np.float32))), (3, 3))
        on_table = distance[(weight > 0) & covered][::STATISTICS_STEP]
        if on_table.size == 0:
            return None
        median = float(np.median(on_table))
        spread = float(np.median(np.abs(on_table - median)))
        result = TableContrast(distance, covered, max(config.min_contrast, median + config.contrast_mads * spread))
        found = cv2.dilate(result.above(0.0).view(np.uint8), np.ones((5, 5), np.uint8)).view(bool)
    return result


def _ring_on(component: NDArray[np.bool_], table: NDArray[np.bool_]) -> float:
    """The share of the ``RING_PX``-wide ring around ``component`` (a crop with room for it) that is ``table``."""
    kernel = np.ones((2 * RING_PX + 1, 2 * RING_PX + 1), np.uint8)
    ring = cv2.dilate(component.view(np.uint8), kernel).view(bool) & ~component
    return float(table[ring].mean()) if ring.any() else 0.0


def _flat_objects(candidates: NDArray[np.bool_], table: NDArray[np.bool_], min_area_px: int) -> NDArray[np.bool_]:
    """The 8-connected components of ``candidates`` of at least ``min_area_px`` whose surrounding ring lies at least
    ``MIN_RING_TABLE`` on ``table``: something lying flat on the table, not the crease where a wall meets it."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(candidates.view(np.uint8), connectivity=8)
    keep = np.zeros(n, dtype=bool)
    h, w = candidates.shape
    for k in range(1, n):
        x, y, bw, bh, area = stats[k]
        if area < min_area_px:
            continue
        x0, y0, x1, y1 = max(0, x - RING_PX), max(0, y - RING_PX), min(w, x + bw + RING_PX), min(h, y + bh + RING_PX)
        keep[k] = _ring_on(labels[y0:y1, x0:x1] == k, table[y0:y1, x0:x1]) >= MIN_RING_TABLE
    # Few components are kept: painting each into its box beats a gather over the whole image.
    flat = np.zeros(candidates.shape, dtype=bool)
    for k in np.flatnonzero(keep):
        x, y, bw, bh, _ = stats[k]
        flat[y : y + bh, x : x + bw] |= labels[y : y + bh, x : x + bw] == k
    return flat


def _depth_and_colour(rgb: NDArray[np.uint8], cues: DepthCues, config: ForegroundConfig) -> NDArray[np.bool_]:
    """Raw depth + colour foreground at the working step (``rgb`` and ``cues`` both at it)."""
    raised, support = cues.raised, cues.support
    contrast = None
    if support is not None and config.table_contrast:
        # Specks of depth noise above the threshold are not objects (and would cut a flat object into pieces).
        raised = cv2.morphologyEx(raised.view(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)).view(bool)
        # The table: the level surface without what stands out of it, grown a little so an object's rim does not
        # darken the table's local colour.
        table = support.surface & ~cv2.dilate(raised.view(np.uint8), np.ones((5, 5), np.uint8)).view(bool)
        contrast = table_contrast(rgb, table, FOREGROUND_WINDOW_PX // SCALE, config)
    if contrast is None:
        # Either cue: a flat object (glasses, a pen) barely stands out of the depth but does of the local colour.
        raw = raised | from_colour(rgb, COLOUR_WINDOW_PX // SCALE)
    else:
        # What stands out, with what differs from the table as strongly as the fixed colour cue asks (an object's
        # flat parts; not the soft shadow around it), and apart from those, what differs from the table by more
        # than its own noise and lies on it all round (a thin, low, pale object).
        raw = raised | contrast.above(COLOUR_THRESHOLD)
        faint = contrast.above(0.0) & ~cv2.dilate(raw.view(np.uint8), np.ones((5, 5), np.uint8)).view(bool)
        # Closed, so that a thin object found in pieces survives the opening that cleans the mask.
        faint = cv2.morphologyEx(faint.view(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)).view(bool)
        raw |= _flat_objects(faint, table & ~faint, MIN_AREA_PX // SCALE**2)
    if support is not None and config.support_outline:
        raw &= support.outline
    return raw


def is_legacy(config: ForegroundConfig) -> bool:
    """Whether ``config`` is the legacy foreground's (no support surface, no table contrast): its depth cue keeps
    the exact box means it was tuned with."""
    return not (config.support_outline or config.table_contrast)


def frame_depth_cues(frame: RGBDFrame, config: ForegroundConfig) -> DepthCues | None:
    """The depth-only cues (:mod:`app.core.depth_cues`) the automatic foreground of ``frame`` under ``config``
    reads; ``None`` for a frame without depth."""
    if frame.depth_m is None:
        return None
    return depth_cues(frame.depth_m, frame.intrinsics, legacy=is_legacy(config))


def _automatic(
    frame: RGBDFrame, config: ForegroundConfig, cues: DepthCues | None = None
) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.int32], ForegroundSource]:
    """Background, depth + colour or colour foreground every ``working_step`` pixels, scaled back nearest-neighbour
    (windows and areas in working pixels, as at Cornell's step of 2); ``cues``: the frame's depth cues when the
    caller found them already."""
    h, w = frame.shape
    step = working_step(frame.shape)
    small_rgb = every(frame.rgb, step)
    source: ForegroundSource
    smooth = None  # the depth's smooth pixels, where border pieces are freed
    if frame.background_rgb is not None:
        raw = from_background(frame)[::step, ::step]
        source = "background"
    elif frame.depth_m is not None:
        if cues is None:
            cues = frame_depth_cues(frame, config)
        elif not cues.matches(frame.depth_m, is_legacy(config)):
            raise ValueError("the depth cues given are not those of this frame's depth under this foreground config")
        assert cues is not None  # the frame has depth
        raw, source = _depth_and_colour(small_rgb, cues, config), "depth+colour"
        if cues.support is not None and config.border_pieces:
            smooth = cues.support.smooth
    else:
        raw, source = from_colour(small_rgb, COLOUR_WINDOW_PX // SCALE), "colour"
    small, small_all, small_labels = _clean(raw, min_area_px=MIN_AREA_PX / SCALE**2, smooth=smooth)
    # 0/1 bytes scaled nearest-neighbour stay 0/1, so the result may be viewed as bool without a comparison.
    full = cv2.resize(small.view(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).view(bool)
    full_all = cv2.resize(small_all.view(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).view(bool)
    labels = cv2.resize(small_labels, (w, h), interpolation=cv2.INTER_NEAREST)
    return full, full_all, labels, source


def find_foreground(
    frame: RGBDFrame,
    *,
    mask: NDArray[np.bool_] | None = None,
    roi: Region | None = None,
    margin_px: int = 0,
    config: ForegroundConfig | None = None,
    depth_cues: DepthCues | None = None,
) -> Foreground:
    """The objects' pixels by the first source available (see the module docstring); ``margin_px`` grows the
    primary object's bounding region; ``depth_cues``: the frame's depth cues (:func:`frame_depth_cues`) when the
    caller found them already (``ValueError`` when they are another depth's). Raises :class:`NoObjectFound` when
    nothing is left."""
    source: ForegroundSource
    objects = labels = None
    if mask is not None:
        if mask.shape != frame.shape:
            raise ValueError(f"mask shape {mask.shape} != frame shape {frame.shape}")
        found, source = np.ascontiguousarray(mask, dtype=bool), "mask"
    elif roi is not None:
        found = np.zeros(frame.shape, dtype=bool)
        found[roi.y0 : roi.y1, roi.x0 : roi.x1] = True
        source = "roi"
    else:
        found, objects, labels, source = _automatic(frame, config or ForegroundConfig(), depth_cues)
    x, y, width, height = cv2.boundingRect(found.view(np.uint8))  # of the non-zero pixels; 0 × 0 when none
    if width == 0:
        raise NoObjectFound(f"no object found in the frame (foreground from {source} is empty)")
    corners = np.array([[x, y], [x + width - 1, y + height - 1]])
    region = Region.around(corners, frame.shape, margin_px=margin_px)
    return Foreground(
        mask=found, region=region, source=source, objects=found if objects is None else objects, labels=labels
    )
