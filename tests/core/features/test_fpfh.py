from __future__ import annotations

import numpy as np
import pytest

from app.core.features.fpfh import FPFH_LENGTH, fpfh


def _sphere_cap(rng: np.random.Generator, n: int = 300, radius: float = 0.03) -> tuple[np.ndarray, np.ndarray]:
    theta = rng.uniform(0, 0.8, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    normals = -np.column_stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
    return np.array([0.0, 0.0, 0.7]) + radius * normals, normals


def test_fixed_length_histogram_that_sums_to_one() -> None:
    points, normals = _sphere_cap(np.random.default_rng(0))
    out = fpfh(points[None], normals[None])
    assert out.shape == (1, FPFH_LENGTH) == (1, 33)
    assert out.sum() == pytest.approx(1.0)


def test_sphere_and_plane_differ_and_too_few_points_give_zeros() -> None:
    rng = np.random.default_rng(1)
    points, normals = _sphere_cap(rng)
    plane = np.column_stack([rng.uniform(-0.03, 0.03, size=(300, 2)), np.full(300, 0.7)])
    flat = np.tile([0.0, 0.0, -1.0], (300, 1))
    valid = np.ones((3, 300), dtype=bool)
    valid[2, 2:] = False
    out = fpfh(np.stack([points, plane, plane]), np.stack([normals, flat, flat]), valid)
    assert np.abs(out[0] - out[1]).sum() > 0.3  # L1 distance between two unit-sum histograms, at most 2
    assert (out[2] == 0).all()
