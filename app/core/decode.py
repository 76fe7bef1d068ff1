"""Decode RGB, depth and mask images from bytes, raising a specific :class:`InvalidFrameError` on bad input.

Supported encodings (sniffed from the leading bytes, never from a file name):

* RGB: PNG or JPEG, 8-bit; greyscale is replicated to three channels, an alpha channel is dropped.
* Depth: 16-bit (or 8-bit) PNG of integer units × ``depth_scale`` metres per unit (0.001 — millimetres — is what
  RealSense and Kinect drivers write); TIFF, float32 metres or integer units × ``depth_scale``; NumPy ``.npy``,
  float metres or integer units × ``depth_scale``. Zero, negative and non-finite values mean "missing".
* Mask: PNG, non-zero = object.
"""

from __future__ import annotations

import io
import struct
from enum import StrEnum
from typing import Literal

import cv2
import numpy as np
import tifffile
from numpy.lib import format as npy_format
from numpy.typing import NDArray

from app.core.png import PNG_MAGIC, decode_png
from app.core.rgbd import MAX_SIDE_PX, CameraIntrinsics, range_to_depth
from app.errors import FrameDtypeError, FrameShapeError, FrameSizeError, ImageDecodeError, IntrinsicsError

JPEG_MAGIC = b"\xff\xd8\xff"
TIFF_MAGICS = (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+")
NPY_MAGIC = b"\x93NUMPY"


class DepthKind(StrEnum):
    """What a depth image's values measure."""

    Z = "z"  # camera z (distance to the image plane), what most RGB-D drivers publish
    RANGE = "range"  # Euclidean distance along each pixel's ray


def sniff_format(data: bytes) -> Literal["png", "jpeg", "tiff", "npy"]:
    """Name the encoding of ``data`` from its magic bytes."""
    if data.startswith(PNG_MAGIC):
        return "png"
    if data.startswith(JPEG_MAGIC):
        return "jpeg"
    if data.startswith(TIFF_MAGICS):
        return "tiff"
    if data.startswith(NPY_MAGIC):
        return "npy"
    raise ImageDecodeError(f"unrecognised image encoding (first bytes {data[:8]!r}); expected PNG, JPEG, TIFF or .npy")


#: The most pixels an uploaded image may have (4096²); checked from the file's header, before it is decoded.
MAX_PIXELS = 4096 * 4096
_JPEG_SOF = frozenset({0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF})


def _jpeg_size(data: bytes) -> tuple[int, int]:
    """(width, height) from a JPEG's first start-of-frame segment, walking the segments' lengths."""
    i = 2
    while i + 9 <= len(data):
        if data[i] != 0xFF:
            raise ImageDecodeError("JPEG: a segment does not start with a marker")
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in _JPEG_SOF:
            height, width = struct.unpack(">HH", data[i + 5 : i + 9])
            return width, height
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:  # segments without a length
            i += 2
            continue
        (length,) = struct.unpack(">H", data[i + 2 : i + 4])
        i += 2 + length
    raise ImageDecodeError("JPEG: no frame header found")


def image_size(data: bytes) -> tuple[int, int]:
    """(width, height) of a PNG, JPEG, TIFF or .npy upload from its header alone, without decoding it."""
    fmt = sniff_format(data)
    if fmt == "png":
        if len(data) < 24 or data[12:16] != b"IHDR":
            raise ImageDecodeError("PNG: no IHDR header")
        width, height = struct.unpack(">II", data[16:24])
        return width, height
    if fmt == "jpeg":
        return _jpeg_size(data)
    if fmt == "tiff":
        try:
            with tifffile.TiffFile(io.BytesIO(data)) as tiff:
                shape = tiff.pages[0].shape  # from the first page's tags; no pixel is read
        except Exception as exc:  # tifffile raises many types for a damaged header
            raise ImageDecodeError(f"TIFF header could not be read: {type(exc).__name__}") from None
        return (shape[1], shape[0]) if len(shape) >= 2 else (shape[0], 1)
    return 0, 0  # .npy: its header is checked where it is read (_read_npy)


def check_pixels(data: bytes, what: str, max_pixels: int = MAX_PIXELS) -> None:
    """Refuse an upload whose header announces more than ``max_pixels`` pixels, or a side over ``MAX_SIDE_PX``,
    before any of it is decoded (a small compressed file can announce a huge image and take gigabytes to decode)."""
    width, height = image_size(data)
    if width > MAX_SIDE_PX or height > MAX_SIDE_PX or width * height > max_pixels:
        raise FrameSizeError(
            f"{what} is {width}x{height} px by its header: at most {max_pixels} pixels, sides up to {MAX_SIDE_PX}"
        )


def _imdecode(data: bytes, flags: int, what: str) -> NDArray:
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), flags)
    if image is None:
        raise ImageDecodeError(f"{what}: the bytes look like an image but could not be decoded (truncated?)")
    return image


def _png_as_stored(data: bytes, what: str) -> NDArray:
    """A PNG's samples unconverted: (H, W) for grey, else (H, W, C) (for depth and masks, where no colour order
    matters)."""
    image = decode_png(data)  # the fast path (app/core/png.py), None for formats it leaves to OpenCV
    return _imdecode(data, cv2.IMREAD_UNCHANGED, what) if image is None else image


def _as_rgb(image: NDArray) -> NDArray:
    """Grey repeated to three channels, alpha dropped (as OpenCV's IMREAD_COLOR does)."""
    if image.ndim == 2:
        return np.repeat(image[:, :, None], 3, axis=2)
    if image.shape[2] == 2:  # grey + alpha
        return np.repeat(image[:, :, :1], 3, axis=2)
    return np.ascontiguousarray(image[:, :, :3])


def decode_rgb(data: bytes, *, max_pixels: int = MAX_PIXELS) -> NDArray[np.uint8]:
    """PNG/JPEG bytes → uint8 (H, W, 3) in RGB order; at most ``max_pixels`` (:func:`check_pixels`)."""
    fmt = sniff_format(data)
    if fmt not in ("png", "jpeg"):
        raise ImageDecodeError(f"rgb must be PNG or JPEG, got {fmt}")
    check_pixels(data, "rgb", max_pixels)
    stored = decode_png(data) if fmt == "png" else None  # the fast path (app/core/png.py), or None
    if stored is not None:
        image = _as_rgb(stored)
    else:
        # Straight to 3-channel RGB (grey is repeated, alpha dropped) at the file's bit depth, so that a 16-bit
        # image is refused below rather than scaled; EXIF orientation is ignored, as the depth image is in sensor
        # layout.
        flags = cv2.IMREAD_COLOR_RGB | cv2.IMREAD_ANYDEPTH | cv2.IMREAD_IGNORE_ORIENTATION
        image = _imdecode(data, flags, "rgb")
    if image.dtype != np.uint8:
        raise FrameDtypeError(f"rgb must be an 8-bit image, got {image.dtype}")
    return image


def _read_tiff(data: bytes) -> NDArray:
    """The first page only: the pixel limit was checked on its tags, and a file of many pages could otherwise
    hold a stack of images, each within the limit, that together take gigabytes."""
    try:
        return tifffile.imread(io.BytesIO(data), key=0)
    except Exception as exc:  # tifffile raises many types (ValueError, TiffFileError, codec errors)
        raise ImageDecodeError(f"depth TIFF could not be decoded: {exc}") from exc


def _read_npy(data: bytes) -> NDArray:
    """A ``.npy`` array read strictly: its header parsed by numpy's own safe header reader, then checked before
    any memory is set aside — a plain numeric dtype, two dimensions (or three with one channel) of at most
    ``MAX_SIDE_PX`` each, and exactly the bytes the header promises (``np.load`` would try to allocate what a
    header claims, and a malformed header raised errors other than ``ValueError``)."""
    stream = io.BytesIO(data)
    try:
        version = npy_format.read_magic(stream)
        if version == (1, 0):
            shape, fortran, dtype = npy_format.read_array_header_1_0(stream, max_header_size=4096)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = npy_format.read_array_header_2_0(stream, max_header_size=4096)
        else:
            raise ValueError(f"unsupported .npy version {version}")
    except Exception as exc:  # the header is client data: whatever it makes numpy raise, it is a bad upload
        raise ImageDecodeError(f"depth .npy header could not be read: {type(exc).__name__}") from None
    if dtype.hasobject or dtype.kind not in "biuf" or dtype.itemsize > 8:
        raise FrameDtypeError(f"depth .npy must hold integer units or floating metres, got dtype {dtype}")
    if not (len(shape) == 2 or (len(shape) == 3 and shape[2] == 1)) or not all(0 < n <= MAX_SIDE_PX for n in shape[:2]):
        raise FrameShapeError(
            f"depth .npy must be a single-channel H x W image, sides up to {MAX_SIDE_PX}, got shape {shape}"
        )
    expected = int(np.prod(shape)) * dtype.itemsize
    body = data[stream.tell() :]
    if len(body) != expected:
        raise ImageDecodeError(f"depth .npy holds {len(body)} bytes of data where its header promises {expected}")
    return np.frombuffer(body, dtype=dtype).reshape(shape, order="F" if fortran else "C")


#: The largest ``depth_scale`` accepted, metres per unit (sensors write millimetres, 0.001, or finer).
MAX_DEPTH_SCALE_M = 1.0


def _to_metres(raw: NDArray, depth_scale: float) -> NDArray[np.float32]:
    """Values past float32's range become inf here, and are then marked missing like every non-positive or
    non-finite value (:func:`decode_depth`): no depth sensor measures 10³⁸ m."""
    if raw.ndim == 3 and raw.shape[2] == 1:
        raw = raw[:, :, 0]
    if raw.ndim != 2:
        raise FrameShapeError(f"depth must be a single-channel H x W image, got shape {raw.shape}")
    if np.issubdtype(raw.dtype, np.floating):
        with np.errstate(over="ignore", invalid="ignore"):
            return raw.astype(np.float32)
    if np.issubdtype(raw.dtype, np.integer) or raw.dtype == np.bool_:
        metres = raw.astype(np.float32) * np.float32(depth_scale)
        metres[raw == 0] = np.nan  # drivers write 0 for "no measurement"
        return metres
    raise FrameDtypeError(f"depth must be integer units or floating metres, got {raw.dtype}")


def decode_depth(
    data: bytes,
    *,
    depth_scale: float = 0.001,
    kind: DepthKind | str = DepthKind.Z,
    intrinsics: CameraIntrinsics | None = None,
    max_pixels: int = MAX_PIXELS,
) -> NDArray[np.float32]:
    """Depth bytes (PNG / TIFF / .npy) → camera-z depth (H, W) float32 metres; NaN = missing.

    ``depth_scale`` (metres per unit) applies to integer encodings only. ``kind="range"`` converts a range image
    to camera z and needs ``intrinsics``. At most ``max_pixels`` (:func:`check_pixels`).
    """
    if not (np.isfinite(depth_scale) and 0 < depth_scale <= MAX_DEPTH_SCALE_M):
        raise FrameDtypeError(
            f"depth_scale must be metres per unit, over 0 and at most {MAX_DEPTH_SCALE_M:g}, got {depth_scale}"
        )
    kind = DepthKind(kind)
    fmt = sniff_format(data)
    if fmt in ("png", "tiff"):  # (a .npy's header is checked where it is read; other formats are refused below)
        check_pixels(data, "depth", max_pixels)
    if fmt == "png":
        raw = _png_as_stored(data, "depth PNG")
    elif fmt == "tiff":
        raw = _read_tiff(data)
    elif fmt == "npy":
        raw = _read_npy(data)
    else:
        raise ImageDecodeError(f"depth must be PNG, TIFF or .npy, got {fmt}")
    depth = _to_metres(np.asarray(raw), depth_scale)
    depth[~(np.isfinite(depth) & (depth > 0))] = np.nan
    if kind is DepthKind.RANGE:
        if intrinsics is None:
            raise IntrinsicsError("a range image needs camera intrinsics to be converted to camera z")
        intrinsics.check_frame(*depth.shape)
        depth = range_to_depth(depth, intrinsics)
    return depth


def decode_mask(data: bytes, *, max_pixels: int = MAX_PIXELS) -> NDArray[np.bool_]:
    """PNG bytes → bool (H, W), True where the pixel is non-zero in any channel."""
    if sniff_format(data) != "png":
        raise ImageDecodeError("mask must be a PNG")
    check_pixels(data, "mask", max_pixels)
    image = _png_as_stored(data, "mask")
    return image.any(axis=2) if image.ndim == 3 else image != 0
