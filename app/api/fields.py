"""Parsing of the ``POST /grasp`` form fields into domain values, with a specific error for each mistake."""

from __future__ import annotations

import json
import re

import numpy as np
from numpy.typing import NDArray

from app.core.features.maps import Region
from app.core.pose import check_transform
from app.core.rgbd import CameraIntrinsics
from app.errors import IntrinsicsError, InvalidFrameError, RequestFieldError

#: The longest number field read, characters (16 numbers of a 4x4 transform need ~400).
MAX_NUMBER_TEXT = 2000
#: The longest single number, characters: enough for any float64 written out, not for a 400-digit integer.
MAX_NUMBER_TOKEN = 32
#: A number as these fields accept it: ASCII digits, an optional sign, point and exponent. Python's own float()
#: would also take "525_0" (as 5250), non-ASCII digits, "nan" and "inf".
_NUMBER_RE = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)


def _token(token: str, what: str) -> float:
    if len(token) > MAX_NUMBER_TOKEN or not _NUMBER_RE.fullmatch(token):
        raise RequestFieldError(f"{what}: {token[:40]!r} is not a number")
    value = float(token)
    if not np.isfinite(value):
        raise RequestFieldError(f"{what}: numbers must be finite, got {token[:40]!r}")
    return value


def _flat_numbers(value: object, what: str) -> list[float]:
    if not isinstance(value, list) or not value or not all(isinstance(v, float) for v in value):
        # (the parse hooks below make every JSON number a float, so a bool, string or object fails here)
        raise RequestFieldError(f"{what}: expected a list of numbers")
    return value


def _flatten(value: object, what: str, square: int | None) -> list[float]:
    """A JSON list of numbers, or a ``square`` × ``square`` matrix of them flattened row by row."""
    if isinstance(value, list) and value and all(isinstance(row, list) for row in value):
        if square is None or len(value) != square or any(len(row) != square for row in value):
            raise RequestFieldError(f"{what}: a matrix here must be {square} x {square}")
        return [number for row in value for number in _flat_numbers(row, what)]
    return _flat_numbers(value, what)


def _numbers(text: str, what: str, square: int | None = None) -> list[float] | dict[str, float]:
    """Numbers from ``a,b,c`` (commas or spaces), a JSON list or matrix, or a JSON object of numbers; each finite,
    ASCII, at most ``MAX_NUMBER_TOKEN`` characters; the text at most ``MAX_NUMBER_TEXT``; a matrix only
    ``square`` × ``square``."""
    text = text.strip()
    if len(text) > MAX_NUMBER_TEXT:
        raise RequestFieldError(f"{what}: {len(text)} characters; at most {MAX_NUMBER_TEXT}")
    if not text.startswith(("[", "{")):
        return [_token(t, what) for t in re.split(r"[,\s]+", text) if t]
    try:
        value = json.loads(
            text,
            parse_float=lambda t: _token(t, what),
            parse_int=lambda t: _token(t, what),
            parse_constant=lambda t: _token(t, what),  # NaN, Infinity: refused
        )
    except (ValueError, RecursionError) as error:
        if isinstance(error, RequestFieldError):
            raise
        raise RequestFieldError(f"{what}: cannot read {text[:80]!r} as JSON numbers") from None
    if isinstance(value, dict):
        if not all(isinstance(v, float) for v in value.values()):
            raise RequestFieldError(f"{what}: every value of the object must be a number")
        return value
    return _flatten(value, what, square)


def parse_intrinsics(text: str | None) -> CameraIntrinsics | None:
    """``fx,fy,cx,cy``, a 3×3 K (9 numbers or nested JSON), ``{"fx": …}``, or a preset name such as ``kinect_v1``."""
    if text is None or not text.strip():
        return None
    if re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", text.strip()):
        return CameraIntrinsics.preset(text.strip())
    values = _numbers(text, "intrinsics", square=3)
    if isinstance(values, dict):
        try:
            return CameraIntrinsics(**{k: values[k] for k in ("fx", "fy", "cx", "cy")})
        except (KeyError, TypeError, ValueError) as error:
            raise IntrinsicsError(f"intrinsics object needs fx, fy, cx, cy: {error}") from None
    if len(values) == 4:
        return CameraIntrinsics(*values)
    if len(values) == 9:
        return CameraIntrinsics.from_matrix(np.reshape(values, (3, 3)))
    raise IntrinsicsError(f"intrinsics need 4 numbers (fx, fy, cx, cy) or 9 (K), got {len(values)}")


def parse_roi(text: str | None, shape: tuple[int, int]) -> Region | None:
    """``x0,y0,x1,y1`` pixels (x1, y1 exclusive), inside an image of ``shape``."""
    if text is None or not text.strip():
        return None
    values = _numbers(text, "roi")
    if isinstance(values, dict) or len(values) != 4:
        raise RequestFieldError(f"roi needs 4 numbers x0,y0,x1,y1, got {text!r}")
    x0, y0, x1, y1 = (round(v) for v in values)
    h, w = shape
    if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
        raise RequestFieldError(f"roi {x0},{y0},{x1},{y1} must satisfy 0 <= x0 < x1 <= {w} and 0 <= y0 < y1 <= {h}")
    return Region(x0, y0, x1, y1)


def parse_transform(text: str | None) -> NDArray[np.float64] | None:
    """A 4×4 camera-to-base transform: 16 numbers (row-major) or nested JSON."""
    if text is None or not text.strip():
        return None
    values = _numbers(text, "camera_to_base", square=4)
    if isinstance(values, dict) or len(values) != 16:
        raise RequestFieldError(f"camera_to_base needs 16 numbers (a 4x4 matrix, row-major), got {text!r}")
    try:
        return check_transform(np.reshape(values, (4, 4)))
    except InvalidFrameError as error:
        raise RequestFieldError(str(error)) from None


#: The most rectangles ``exclude`` takes, and its longest text, characters (five numbers of ~12 each a rectangle).
MAX_EXCLUDED = 50
MAX_EXCLUDE_TEXT = 80 * MAX_EXCLUDED


#: How the field errors name a group's size.
NUMBER_WORDS = {3: "three", 5: "five"}


def _number_groups(text: str, name: str, size: int, max_text: int, meaning: str) -> NDArray[np.float64]:
    """The field ``name``'s ``text`` as (n, ``size``) numbers: comma- or space-separated in groups of ``size``, or a
    JSON list of ``size``-number lists; at most ``max_text`` characters. ``meaning`` names a group's numbers."""
    if len(text) > max_text:
        raise RequestFieldError(f"{name}: {len(text)} characters; at most {max_text}")
    if text.startswith("["):
        try:
            rows = json.loads(
                text,
                parse_float=lambda t: _token(t, name),
                parse_int=lambda t: _token(t, name),
                parse_constant=lambda t: _token(t, name),
            )
        except (ValueError, RecursionError) as error:
            if isinstance(error, RequestFieldError):
                raise
            raise RequestFieldError(f"{name}: cannot read {text[:80]!r} as JSON numbers") from None
        nested = isinstance(rows, list) and all(isinstance(row, list) for row in rows)
        if not nested or not all(len(row) == size and all(isinstance(v, float) for v in row) for row in rows):
            raise RequestFieldError(f"{name}: a JSON list here must hold lists of {NUMBER_WORDS[size]} numbers")
        values = [v for row in rows for v in row]
    else:
        values = [_token(t, name) for t in re.split(r"[,\s]+", text) if t]
    if not values or len(values) % size:
        raise RequestFieldError(f"{name}: needs groups of {NUMBER_WORDS[size]} numbers ({meaning}), got {len(values)}")
    return np.reshape(np.asarray(values, dtype=np.float64), (-1, size))


def _centres_inside(centres: NDArray[np.float64], shape: tuple[int, int], name: str, noun: str) -> float:
    """Check that each (x, y) of ``centres`` (frame pixels) lies inside an image of ``shape``; returns its diagonal
    (pixels), the longest size a field may give."""
    h, w = shape
    for k, (x, y) in enumerate(centres):
        if not (0 <= x <= w and 0 <= y <= h):
            raise RequestFieldError(f"{name}: {noun} {k}'s centre ({x:g}, {y:g}) lies outside the {w}x{h} image")
    return float(np.hypot(h, w))


def parse_exclude(text: str | None, shape: tuple[int, int]) -> NDArray[np.float64] | None:
    """Rectangles not to answer again (grasps already tried), (n, 5): five numbers each, ``x, y, angle_rad,
    opening_px, jaw_px`` (frame pixels, radians, as the answer's rectangles), either comma- or space-separated in
    groups of five or a JSON list of five-number lists; at most :data:`MAX_EXCLUDED`; each centre inside an image of
    ``shape``, each size positive and at most its diagonal."""
    if text is None or not text.strip():
        return None
    rectangles = _number_groups(text.strip(), "exclude", 5, MAX_EXCLUDE_TEXT, "x, y, angle_rad, opening_px, jaw_px")
    if len(rectangles) > MAX_EXCLUDED:
        raise RequestFieldError(f"exclude: {len(rectangles)} rectangles; at most {MAX_EXCLUDED}")
    diagonal = _centres_inside(rectangles[:, :2], shape, "exclude", "rectangle")
    for k, (_, _, _, opening, jaw) in enumerate(rectangles):
        if not (0 < opening <= diagonal and 0 < jaw <= diagonal):
            raise RequestFieldError(f"exclude: rectangle {k}'s sizes must be in (0, {diagonal:.0f}] px")
    return rectangles


#: The most discs ``avoid`` takes, and its longest text, characters.
MAX_AVOIDED = 50
MAX_AVOID_TEXT = 50 * MAX_AVOIDED


def parse_avoid(text: str | None, shape: tuple[int, int]) -> NDArray[np.float64] | None:
    """Discs whose grasps are answered last (places a robot failed at), (n, 3): ``x, y, radius_px`` (frame pixels),
    comma- or space-separated in groups of three or a JSON list of three-number lists; at most :data:`MAX_AVOIDED`;
    each centre inside an image of ``shape``, each radius positive and at most its diagonal."""
    if text is None or not text.strip():
        return None
    discs = _number_groups(text.strip(), "avoid", 3, MAX_AVOID_TEXT, "x, y, radius_px")
    if len(discs) > MAX_AVOIDED:
        raise RequestFieldError(f"avoid: {len(discs)} discs; at most {MAX_AVOIDED}")
    diagonal = _centres_inside(discs[:, :2], shape, "avoid", "disc")
    for k, radius in enumerate(discs[:, 2]):
        if not 0 < radius <= diagonal:
            raise RequestFieldError(f"avoid: disc {k}'s radius must be in (0, {diagonal:.0f}] px")
    return discs
