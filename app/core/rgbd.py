"""RGB-D frames and pinhole cameras.

Frames and units:

* Image frame: pixel (u, v) = (x, y), x to the right, y down, origin at the centre of the top-left pixel.
* Camera optical frame (REP-103 ``*_optical``): x right, y down, z forward along the optical axis, metres.
* ``depth_m`` is the camera **z** of each pixel's surface point, metres; NaN marks a missing measurement.
  A *range* image instead holds the Euclidean distance along each pixel's ray; :func:`range_to_depth` converts.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.errors import (
    EmptyDepthError,
    FrameDtypeError,
    FrameShapeError,
    FrameSizeError,
    IntrinsicsError,
)

#: Accepted image sizes, pixels per side: below, no grasp rectangle fits; above, it is not a depth camera frame.
MIN_SIDE_PX = 16
MAX_SIDE_PX = 8192
#: Depth a camera can measure, metres: a value outside is no measurement (a sensor's code for "none", a unit
#: mistake such as a float image in millimetres, or an overflow) and is marked missing like zero and NaN. Every
#: frame of the development data lies within (Cornell 0.03–2.0 m, Jacquard 0.6–4.2 m).
MIN_DEPTH_M = 1e-3
MAX_DEPTH_M = 100.0
#: Focal lengths a pinhole camera model may have, pixels: outside, the arithmetic of back-projection and of sizes in
#: pixels overflows or underflows (1e-40 px gave infinities in the features). Checked against the frame too: its
#: field of view must lie within [MIN_FOV_DEG, MAX_FOV_DEG] along each axis.
MIN_FOCAL_PX = 1.0
MAX_FOCAL_PX = 1e6
MIN_FOV_DEG = 0.1
MAX_FOV_DEG = 175.0


@dataclass(frozen=True, slots=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels: focal lengths ``fx, fy`` and principal point ``cx, cy`` (no distortion)."""

    fx: float
    fy: float
    cx: float
    cy: float

    PRESETS: ClassVar[dict[str, tuple[float, float, float, float]]] = {
        # Microsoft Kinect v1 colour camera at 640x480, the values GG-CNN-style work uses for Cornell.
        "kinect_v1": (525.0, 525.0, 319.5, 239.5),
    }

    def __post_init__(self) -> None:
        values = np.array([self.fx, self.fy, self.cx, self.cy], dtype=np.float64)
        if not np.isfinite(values).all():
            raise IntrinsicsError(f"intrinsics must be finite, got fx={self.fx} fy={self.fy} cx={self.cx} cy={self.cy}")
        if not (MIN_FOCAL_PX <= self.fx <= MAX_FOCAL_PX and MIN_FOCAL_PX <= self.fy <= MAX_FOCAL_PX):
            raise IntrinsicsError(
                f"focal lengths must be in [{MIN_FOCAL_PX:g}, {MAX_FOCAL_PX:g}] pixels, got fx={self.fx}, fy={self.fy}"
            )
        reach = 3 * MAX_SIDE_PX
        if not (abs(self.cx) <= reach and abs(self.cy) <= reach):
            raise IntrinsicsError(
                f"principal point must lie within {reach} px of the image, got cx={self.cx}, cy={self.cy}"
            )
        for name in ("fx", "fy", "cx", "cy"):
            object.__setattr__(self, name, float(getattr(self, name)))

    def check_frame(self, height: int, width: int) -> None:
        """Refuse (:class:`IntrinsicsError`) a camera that cannot have taken a ``height`` × ``width`` frame: a
        principal point more than one frame's size beyond its edges, or a field of view outside
        [``MIN_FOV_DEG``, ``MAX_FOV_DEG``] along either axis (a frame cropped from a larger one keeps its camera's
        focal lengths and has a narrower view, so the lower bound is far below any lens's)."""
        if not (-width <= self.cx <= 2 * width and -height <= self.cy <= 2 * height):
            raise IntrinsicsError(
                f"principal point ({self.cx:g}, {self.cy:g}) px is more than a frame's size outside the "
                f"{height}x{width} frame: not this frame's camera"
            )
        fov_x = np.degrees(2 * np.arctan(width / (2 * self.fx)))
        fov_y = np.degrees(2 * np.arctan(height / (2 * self.fy)))
        if not (MIN_FOV_DEG <= fov_x <= MAX_FOV_DEG and MIN_FOV_DEG <= fov_y <= MAX_FOV_DEG):
            raise IntrinsicsError(
                f"fx={self.fx:g}, fy={self.fy:g} px give a {fov_x:.3g}° x {fov_y:.3g}° field of view over the "
                f"{height}x{width} frame; a pinhole camera's lies within [{MIN_FOV_DEG:g}°, {MAX_FOV_DEG:g}°]"
            )

    @classmethod
    def from_matrix(cls, k: ArrayLike) -> CameraIntrinsics:
        """From a 3×3 camera matrix ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` (skew must be zero)."""
        m = np.asarray(k, dtype=np.float64)
        if m.shape != (3, 3):
            raise IntrinsicsError(f"camera matrix must be 3x3, got shape {m.shape}")
        expected_last_row = np.array([0.0, 0.0, 1.0])
        if not np.allclose(m[2], expected_last_row) or abs(m[1, 0]) > 1e-9:
            raise IntrinsicsError(f"not a pinhole camera matrix (last row {m[2].tolist()}, K[1,0]={m[1, 0]})")
        if abs(m[0, 1]) > 1e-9:
            raise IntrinsicsError(f"skewed camera matrices are not supported (K[0,1]={m[0, 1]})")
        return cls(fx=m[0, 0], fy=m[1, 1], cx=m[0, 2], cy=m[1, 2])

    @classmethod
    def preset(cls, name: str) -> CameraIntrinsics:
        """A named camera model, e.g. ``"kinect_v1"`` (Cornell); unknown names raise :class:`IntrinsicsError`."""
        try:
            return cls(*cls.PRESETS[name])
        except KeyError:
            known = ", ".join(sorted(cls.PRESETS))
            raise IntrinsicsError(f"unknown camera preset {name!r}; known presets: {known}") from None

    def matrix(self) -> NDArray[np.float64]:
        """The 3×3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def ray_directions(self, height: int, width: int, x0: int = 0, y0: int = 0) -> NDArray[np.float64]:
        """Per-pixel ray directions (H, W, 3) scaled to z = 1, camera optical frame, for the ``height``×``width``
        window whose top-left pixel is (``x0``, ``y0``)."""
        u = (np.arange(x0, x0 + width, dtype=np.float64) - self.cx) / self.fx
        v = (np.arange(y0, y0 + height, dtype=np.float64) - self.cy) / self.fy
        rays = np.empty((height, width, 3), dtype=np.float64)
        rays[..., 0] = u[None, :]
        rays[..., 1] = v[:, None]
        rays[..., 2] = 1.0
        return rays

    def project(self, points_m: ArrayLike) -> NDArray[np.float64]:
        """Camera-frame points (..., 3) in metres → pixel coordinates (..., 2) as (x, y)."""
        p = np.asarray(points_m, dtype=np.float64)
        z = p[..., 2]
        return np.stack([self.fx * p[..., 0] / z + self.cx, self.fy * p[..., 1] / z + self.cy], axis=-1)


#: Bytes the ray-length cache may hold: a few cameras' worth at 640 × 480 (2.5 MB each); the key is chosen by
#: clients (intrinsics and size), so the bound is on bytes, not entries, and larger frames are not cached at all.
RAY_CACHE_BYTES = 32 * 1024 * 1024
_ray_cache: OrderedDict[tuple[CameraIntrinsics, int, int], NDArray[np.float64]] = OrderedDict()
_ray_cache_lock = threading.Lock()


def _ray_lengths(intrinsics: CameraIntrinsics, height: int, width: int) -> NDArray[np.float64]:
    """(H, W) length of each pixel's ray scaled to z = 1, ‖(u, v, 1)‖, read-only; cached (least recently used
    out first, within ``RAY_CACHE_BYTES``), since a service sees the same camera on every request (building the
    (H, W, 3) rays and their norm took ~16 ms per 640×480 frame)."""
    key = (intrinsics, height, width)
    with _ray_cache_lock:
        if (cached := _ray_cache.get(key)) is not None:
            _ray_cache.move_to_end(key)
            return cached
    u = (np.arange(width, dtype=np.float64) - intrinsics.cx) / intrinsics.fx
    v = (np.arange(height, dtype=np.float64) - intrinsics.cy) / intrinsics.fy
    lengths = np.sqrt(u[None, :] ** 2 + v[:, None] ** 2 + 1.0)  # the sum in np.linalg.norm's order: same bits
    lengths.setflags(write=False)
    if lengths.nbytes <= RAY_CACHE_BYTES // 4:
        with _ray_cache_lock:
            _ray_cache[key] = lengths
            while sum(a.nbytes for a in _ray_cache.values()) > RAY_CACHE_BYTES:
                _ray_cache.popitem(last=False)
    return lengths


def range_to_depth(range_m: NDArray[np.floating], intrinsics: CameraIntrinsics) -> NDArray[np.float32]:
    """Euclidean range along each pixel's ray (H, W) metres → camera z (H, W) metres; NaN stays NaN."""
    return (range_m / _ray_lengths(intrinsics, *range_m.shape)).astype(np.float32)


def depth_to_range(depth_m: NDArray[np.floating], intrinsics: CameraIntrinsics) -> NDArray[np.float32]:
    """Camera z (H, W) metres → Euclidean range along each ray (H, W) metres; the inverse of range_to_depth."""
    return (depth_m * _ray_lengths(intrinsics, *depth_m.shape)).astype(np.float32)


def backproject(depth_m: NDArray[np.floating], intrinsics: CameraIntrinsics) -> NDArray[np.float32]:
    """Organised point cloud (H, W, 3) in the camera optical frame, metres; NaN where depth is missing."""
    rays = intrinsics.ray_directions(*depth_m.shape)
    return (rays * depth_m[..., None]).astype(np.float32)


def _check_size(shape: tuple[int, ...], what: str) -> None:
    h, w = shape[:2]
    if not (MIN_SIDE_PX <= h <= MAX_SIDE_PX and MIN_SIDE_PX <= w <= MAX_SIDE_PX):
        raise FrameSizeError(f"{what} is {h}x{w} px; each side must be in [{MIN_SIDE_PX}, {MAX_SIDE_PX}]")


def clean_depth(depth_m: NDArray[np.floating]) -> NDArray[np.float32]:
    """``depth_m`` as :class:`RGBDFrame` holds it: a float32 copy with NaN wherever the value is not a number of
    metres within [``MIN_DEPTH_M``, ``MAX_DEPTH_M``] (what a frame built from ``depth_m`` will hold, bit for bit)."""
    return _cleaned(depth_m)[0]


def _cleaned(depth_m: NDArray[np.floating]) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    depth = depth_m.astype(np.float32, copy=True)
    with np.errstate(invalid="ignore"):
        valid = (depth >= np.float32(MIN_DEPTH_M)) & (depth <= np.float32(MAX_DEPTH_M))  # False for NaN
    depth[~valid] = np.nan
    return depth, valid


def _check_rgb(rgb: NDArray, what: str) -> None:
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise FrameShapeError(f"{what} must be H x W x 3, got shape {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise FrameDtypeError(f"{what} must be uint8, got {rgb.dtype}")
    _check_size(rgb.shape, what)


@dataclass(frozen=True, eq=False)
class RGBDFrame:
    """One aligned RGB-D frame.

    Attributes:
        rgb: colour image, uint8 (H, W, 3), RGB channel order.
        depth_m: camera z per pixel, float32 (H, W), metres; NaN = missing. ``None`` for an RGB-only frame.
        intrinsics: the camera model of both images; ``None`` when unknown (no 3-D pose then).
        background_rgb: optional image of the empty scene, uint8 (H, W, 3), for background subtraction.

    Depth values that are not metres within [``MIN_DEPTH_M``, ``MAX_DEPTH_M``] are turned into NaN on
    construction. The intrinsics are not checked against the frame's size here (a crop of a frame keeps its
    camera): where a frame enters the service, :meth:`CameraIntrinsics.check_frame` is.
    """

    rgb: NDArray[np.uint8]
    depth_m: NDArray[np.float32] | None = None
    intrinsics: CameraIntrinsics | None = None
    background_rgb: NDArray[np.uint8] | None = None
    valid_depth: NDArray[np.bool_] | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        _check_rgb(self.rgb, "rgb")
        if self.depth_m is not None:
            self._set_depth(self.depth_m)
        if self.background_rgb is not None:
            _check_rgb(self.background_rgb, "background")
            if self.background_rgb.shape != self.rgb.shape:
                raise FrameShapeError(
                    f"background shape {self.background_rgb.shape[:2]} != rgb shape {self.rgb.shape[:2]}"
                )
        if self.intrinsics is not None and not isinstance(self.intrinsics, CameraIntrinsics):
            raise FrameDtypeError(f"intrinsics must be CameraIntrinsics, got {type(self.intrinsics).__name__}")

    def _set_depth(self, depth: NDArray) -> None:
        if depth.ndim != 2:
            raise FrameShapeError(f"depth must be H x W, got shape {depth.shape}")
        if depth.shape != self.rgb.shape[:2]:
            raise FrameShapeError(f"depth shape {depth.shape} != rgb shape {self.rgb.shape[:2]}")
        if not np.issubdtype(depth.dtype, np.floating):
            raise FrameDtypeError(f"depth must be floating-point metres, got {depth.dtype}")
        depth, valid = _cleaned(depth)
        if not valid.any():
            raise EmptyDepthError(
                f"depth has no valid pixel: none within [{MIN_DEPTH_M:g}, {MAX_DEPTH_M:g}] m (all missing, zero, "
                "negative or out of range: a depth_scale or a float image in the wrong unit?)"
            )
        depth.setflags(write=False)
        valid.setflags(write=False)
        object.__setattr__(self, "depth_m", depth)
        object.__setattr__(self, "valid_depth", valid)

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) in pixels."""
        return (int(self.rgb.shape[0]), int(self.rgb.shape[1]))

    @property
    def has_depth(self) -> bool:
        """Whether the frame carries a depth map."""
        return self.depth_m is not None

    def point_cloud(self) -> NDArray[np.float32]:
        """Organised cloud (H, W, 3), camera optical frame, metres; needs depth and intrinsics."""
        h, w = self.shape
        return self.point_cloud_window(0, 0, w, h)

    def point_cloud_window(self, x0: int, y0: int, x1: int, y1: int) -> NDArray[np.float32]:
        """Organised cloud of the pixels ``[x0, x1) × [y0, y1)``, (y1−y0, x1−x0, 3), camera optical frame, metres."""
        if self.depth_m is None:
            raise EmptyDepthError("this frame has no depth map, so it has no point cloud")
        if self.intrinsics is None:
            raise IntrinsicsError("camera intrinsics are needed to back-project depth into a point cloud")
        depth = self.depth_m[y0:y1, x0:x1]
        intrinsics = self.intrinsics
        # x = u·z, y = v·z straight into float32 planes: an (H, W, 3) float64 ray array cost as much again.
        u = ((np.arange(x0, x0 + depth.shape[1], dtype=np.float64) - intrinsics.cx) / intrinsics.fx)[None, :]
        v = ((np.arange(y0, y0 + depth.shape[0], dtype=np.float64) - intrinsics.cy) / intrinsics.fy)[:, None]
        cloud = np.empty((*depth.shape, 3), dtype=np.float32)
        cloud[..., 0] = u * depth
        cloud[..., 1] = v * depth
        cloud[..., 2] = depth
        return cloud
