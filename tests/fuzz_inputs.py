"""Hypothesis strategies for hostile uploads, shared by the fuzz tests and ``make fuzz`` (benchmarks/fuzz.py).

An upload is random bytes, a valid file of one small synthetic scene (the colour PNG, a 16-bit depth PNG, a
float32 TIFF, a ``.npy``, a mask PNG), or such a file truncated or with bytes overwritten. The valid files come
from one scene at one size, so a draw that picks valid parts for every field reaches the detector.
"""

from __future__ import annotations

import io
import struct
import zlib
from functools import cache

import cv2
import numpy as np
import schemathesis
import tifffile
from hypothesis import strategies as st

from app.core.png import PNG_MAGIC
from tests.factories import make_scene


@cache
def valid_files() -> dict[str, bytes]:
    """The scene's files by kind (160 × 120 pixels, one object)."""
    frame = make_scene(seed=31, small=True, n_objects=1).sample.frame
    assert frame.depth_m is not None
    depth_mm = np.nan_to_num(frame.depth_m * 1000).astype(np.uint16)
    tiff, npy = io.BytesIO(), io.BytesIO()
    tifffile.imwrite(tiff, frame.depth_m.astype(np.float32))
    np.save(npy, frame.depth_m.astype(np.float32), allow_pickle=False)
    mask = (frame.depth_m < np.nanmedian(frame.depth_m)).astype(np.uint8) * 255
    return {
        "rgb_png": cv2.imencode(".png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))[1].tobytes(),
        "rgb_jpeg": cv2.imencode(".jpg", frame.rgb)[1].tobytes(),
        "depth_png": cv2.imencode(".png", depth_mm)[1].tobytes(),
        "depth_tiff": tiff.getvalue(),
        "depth_npy": npy.getvalue(),
        "mask_png": cv2.imencode(".png", mask)[1].tobytes(),
    }


def png_chunk(kind: bytes, body: bytes) -> bytes:
    """One PNG chunk: length, type, body and CRC."""
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def png_claiming(width: int, height: int, bit_depth: int = 8, colour: int = 2) -> bytes:
    """A small PNG whose header announces ``width`` × ``height`` (its pixel data is a few bytes)."""
    header = struct.pack(">IIBBBBB", width, height, bit_depth, colour, 0, 0, 0)
    body = png_chunk(b"IDAT", zlib.compress(b"\0" * 64))
    return PNG_MAGIC + png_chunk(b"IHDR", header) + body + png_chunk(b"IEND", b"")


def _overwritten(data: bytes, at: int, patch: bytes) -> bytes:
    at %= len(data)
    return data[:at] + patch + data[at + len(patch) :]


def valid_file() -> st.SearchStrategy[bytes]:
    return st.sampled_from(sorted(valid_files())).map(lambda kind: valid_files()[kind])


def truncated_file() -> st.SearchStrategy[bytes]:
    return st.tuples(valid_file(), st.floats(0.0, 1.0, exclude_max=True)).map(
        lambda pair: pair[0][: int(len(pair[0]) * pair[1])]
    )


def overwritten_file() -> st.SearchStrategy[bytes]:
    """A valid file with a few bytes replaced, most often in its header (the first 64 bytes)."""
    offset = st.one_of(st.integers(0, 63), st.integers(0, 10**6))
    return st.builds(_overwritten, valid_file(), offset, st.binary(min_size=1, max_size=8))


def uploads() -> st.SearchStrategy[bytes]:
    """Any of the above."""
    return st.one_of(st.binary(max_size=512), valid_file(), truncated_file(), overwritten_file())


#: Values a real client sends for the frame of :func:`valid_files` (160 × 120), by form field.
PLAUSIBLE_FIELDS: dict[str, list[str | None]] = {
    "intrinsics": [None, "131.25,131.25,79.5,59.5", "kinect_v1"],
    "roi": [None, "10,10,150,110"],
    "camera_to_base": [None, "1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1"],
    "gripper": [None, "rethink_electric", '{"max_opening_m": 0.08, "plate_width_m": 0.02}'],
    "depth_kind": ["z"],
}


@schemathesis.hook("flatmap_body")
def plausible_fields(_context: schemathesis.HookContext, body: object) -> st.SearchStrategy[object]:
    """A multipart body's text fields, each kept as drawn or replaced by a plausible value: a schema-valid string
    is almost never parseable intrinsics, and without this no fuzzed request would get past the field parsers."""
    if not isinstance(body, dict) or not PLAUSIBLE_FIELDS.keys() & body.keys():
        return st.just(body)
    choices = {
        key: st.one_of(st.just(value), st.sampled_from(PLAUSIBLE_FIELDS[key])) if key in PLAUSIBLE_FIELDS
        else st.just(value)
        for key, value in body.items()
    }  # fmt: skip
    return st.fixed_dictionaries(choices).map(lambda drawn: {k: v for k, v in drawn.items() if v is not None})
