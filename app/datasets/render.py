"""Overlays of labelled rectangles, so a person can check a dataset's conventions by eye."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from app.core.rectangles import GraspRectangle
from app.datasets.sample import GraspSample

#: Colours, RGB: the closing edges (where the jaws travel, across the object) and the jaw plates.
CLOSING_RGB = (230, 40, 40)
JAW_RGB = (40, 200, 60)
CENTRE_RGB = (40, 90, 240)


def draw_rectangles(rgb: NDArray[np.uint8], rectangles: Sequence[GraspRectangle]) -> NDArray[np.uint8]:
    """A copy of ``rgb`` with each rectangle drawn: closing edges red, jaw edges green, centre blue."""
    canvas = np.ascontiguousarray(rgb.copy())
    for rectangle in rectangles:
        c = np.round(rectangle.corners()).astype(np.int32)
        for a, b in ((0, 1), (3, 2)):  # closing-axis edges
            cv2.line(canvas, tuple(c[a]), tuple(c[b]), CLOSING_RGB, 1, cv2.LINE_AA)
        for a, b in ((1, 2), (0, 3)):  # jaw edges
            cv2.line(canvas, tuple(c[a]), tuple(c[b]), JAW_RGB, 2, cv2.LINE_AA)
        cv2.circle(canvas, (round(rectangle.x), round(rectangle.y)), 2, CENTRE_RGB, -1)
    return canvas


def _label(image: NDArray[np.uint8], text: str) -> NDArray[np.uint8]:
    cv2.putText(image, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(image, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA)
    return image


def render_sample(sample: GraspSample) -> NDArray[np.uint8]:
    """Side-by-side RGB panels: the positives on the left, the negatives on the right."""
    left = _label(draw_rectangles(sample.frame.rgb, sample.positives), f"{sample.sample_id} positives")
    right = _label(draw_rectangles(sample.frame.rgb, sample.negatives), f"{sample.sample_id} negatives")
    return np.concatenate([left, right], axis=1)


def write_overlay(sample: GraspSample, out_dir: Path) -> Path:
    """Write ``<sample id>.png`` (slashes in the id become ``_``) under ``out_dir``; returns the path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{sample.sample_id.replace('/', '_')}.png"
    if not cv2.imwrite(str(path), cv2.cvtColor(render_sample(sample), cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")
    return path
