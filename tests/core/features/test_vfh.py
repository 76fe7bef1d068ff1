from __future__ import annotations

import numpy as np
import pytest

from app.core.features.vfh import SHAPE_BINS, VFH_LENGTH, VIEWPOINT_BINS, vfh

BLOCKS = [slice(k * SHAPE_BINS, (k + 1) * SHAPE_BINS) for k in range(4)] + [slice(4 * SHAPE_BINS, VFH_LENGTH)]


def _bump(rng: np.random.Generator, n: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """Points on a Gaussian bump z = 0.7 − 0.02·exp(−r²/2σ²) seen from the camera, with exact normals."""
    xy = rng.uniform(-0.05, 0.05, size=(n, 2))
    sigma = 0.02
    bump = 0.02 * np.exp(-(xy**2).sum(axis=1) / (2 * sigma**2))
    z = 0.7 - bump
    grad = (bump / sigma**2)[:, None] * xy  # dz/dx, dz/dy
    normals = np.column_stack([-grad, np.ones(n)])  # (−z_x, −z_y, 1) then flip towards the camera
    normals = -normals / np.linalg.norm(normals, axis=1, keepdims=True)
    return np.column_stack([xy, z]), normals


def test_length_and_each_block_sums_to_one() -> None:
    points, normals = _bump(np.random.default_rng(0))
    descriptor = vfh(points, normals)[0]
    assert descriptor.shape == (VFH_LENGTH,) == (4 * 45 + VIEWPOINT_BINS,)
    for block in BLOCKS:
        assert descriptor[block].sum() == pytest.approx(1.0, abs=1e-9)


def test_same_points_in_any_order_give_the_same_descriptor() -> None:
    rng = np.random.default_rng(1)
    points, normals = _bump(rng)
    order = rng.permutation(len(points))
    np.testing.assert_array_equal(vfh(points, normals), vfh(points, normals))
    np.testing.assert_allclose(vfh(points, normals), vfh(points[order], normals[order]), atol=1e-12)


def test_translation_keeps_the_shape_part_and_scaling_keeps_the_distance_histogram() -> None:
    points, normals = _bump(np.random.default_rng(2))
    base = vfh(points, normals)[0]
    moved = vfh(points + np.array([0.1, -0.05, 0.2]), normals)[0]
    np.testing.assert_allclose(base[: 4 * SHAPE_BINS], moved[: 4 * SHAPE_BINS], atol=1e-9)
    assert not np.allclose(base[4 * SHAPE_BINS :], moved[4 * SHAPE_BINS :])  # the viewpoint part does move
    scaled = vfh(points * 2.0, normals)[0]
    np.testing.assert_allclose(base[BLOCKS[3]], scaled[BLOCKS[3]], atol=1e-9)


def test_a_plane_facing_the_camera_puts_every_angle_in_the_middle_bin() -> None:
    rng = np.random.default_rng(3)
    points = np.column_stack([rng.uniform(-0.05, 0.05, size=(300, 2)), np.full(300, 0.7)])
    normals = np.tile([0.0, 0.0, -1.0], (300, 1))
    descriptor = vfh(points, normals)[0]
    for block in BLOCKS[:3]:  # θ = 0, α = 0, φ = 0 → bin 22 of 45
        assert descriptor[block][SHAPE_BINS // 2] == pytest.approx(1.0)
    # Normals point straight back at a camera looking along +z: n·v ≈ 1 → the last viewpoint bins.
    assert descriptor[BLOCKS[4]][-2:].sum() == pytest.approx(1.0)


def test_bump_and_plane_differ() -> None:
    rng = np.random.default_rng(4)
    points, normals = _bump(rng)
    flat = np.tile([0.0, 0.0, -1.0], (len(points), 1))
    assert np.abs(vfh(points, normals) - vfh(points, flat)).sum() > 0.5


def test_batches_with_invalid_samples_and_too_few_points() -> None:
    points, normals = _bump(np.random.default_rng(5), n=50)
    batch_points = np.stack([points, points])
    batch_normals = np.stack([normals, normals])
    valid = np.ones((2, 50), dtype=bool)
    valid[1, 2:] = False  # the second set keeps two points: too few
    batch_points[0, 10] = np.nan  # a NaN point is left out, not propagated
    out = vfh(batch_points, batch_normals, valid)
    assert np.isfinite(out).all()
    np.testing.assert_allclose(out[0], vfh(np.delete(points, 10, 0), np.delete(normals, 10, 0))[0], atol=1e-6)
    assert (out[1] == 0).all()


def test_shape_mismatch_is_refused() -> None:
    with pytest.raises(ValueError, match="must both be"):
        vfh(np.zeros((2, 5, 3)), np.zeros((2, 4, 3)))
