from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from app.core.features.image_filters import (
    EDGE_ANGLES_DEG,
    N_BINS,
    filter_maps,
    filter_names,
    laws_masks,
    nevatia_babu_mask,
    to_bins,
)


def test_seventeen_named_channels() -> None:
    names = filter_names()
    assert len(names) == 17 == len(set(names))
    assert names[:2] == ["colour.Cb", "colour.Cr"] and names[-1] == "edge.150"
    assert set(laws_masks()) == {a + b for a in ("L3", "E3", "S3") for b in ("L3", "E3", "S3")}


def test_nevatia_babu_masks_match_the_classic_ones() -> None:
    # An edge running along +y; its positive side is that of the normal (-sin θ, cos θ) = (-1, 0), the left.
    np.testing.assert_array_equal(nevatia_babu_mask(90), [[100, 100, 0, -100, -100]] * 5)
    np.testing.assert_array_equal(
        nevatia_babu_mask(0), np.array([[-100] * 5, [-100] * 5, [0] * 5, [100] * 5, [100] * 5])
    )
    thirty = nevatia_babu_mask(30)
    assert set(np.abs(thirty).ravel().tolist()) <= {0, 31, 77, 92, 100}
    for angle in EDGE_ANGLES_DEG:
        mask = nevatia_babu_mask(angle)
        assert mask.sum() == pytest.approx(0.0, abs=1e-9), "a step-edge mask has zero mean"
        np.testing.assert_array_equal(mask, -np.rot90(mask, 2))  # antisymmetric about the centre


def test_uniform_patch_puts_all_mass_in_one_bin() -> None:
    rgb = np.full((40, 50, 3), (30, 160, 220), dtype=np.uint8)
    maps = filter_maps(rgb)
    for channel, bins in zip(filter_names(), maps.bins, strict=True):
        counts = np.bincount(bins.ravel(), minlength=N_BINS)
        assert counts.max() == bins.size, channel
        if not channel.startswith(("colour", "texture.L3L3")):
            assert counts[0] == bins.size, f"{channel}: zero-mean masks give no energy on a flat patch"


@pytest.mark.parametrize("edge_angle_deg", EDGE_ANGLES_DEG)
def test_edge_channel_of_the_matching_orientation_responds_most(edge_angle_deg: int) -> None:
    h = w = 81
    yy, xx = np.mgrid[0:h, 0:w] - 40.0
    theta = math.radians(edge_angle_deg)
    side = -xx * math.sin(theta) + yy * math.cos(theta)  # signed distance from a line along theta
    grey = np.where(side > 0, 110, 100).astype(np.uint8)  # a faint step: no channel saturates
    maps = filter_maps(np.dstack([grey] * 3))
    centre = maps.energy[-6:, 35:46, 35:46].mean(axis=(1, 2))
    assert int(np.argmax(centre)) == EDGE_ANGLES_DEG.index(edge_angle_deg)


def test_colour_channels_follow_chroma() -> None:
    blue = filter_maps(np.full((20, 20, 3), (0, 0, 255), np.uint8)).energy
    red = filter_maps(np.full((20, 20, 3), (255, 0, 0), np.uint8)).energy
    assert blue[0].mean() > 0.9 and red[1].mean() > 0.9  # Cb high for blue, Cr high for red
    assert blue[1].mean() < red[1].mean() and red[0].mean() < blue[0].mean()


def test_energies_and_bins_are_bounded() -> None:
    rgb = np.random.default_rng(0).integers(0, 256, size=(60, 80, 3), dtype=np.uint8)
    maps = filter_maps(rgb)
    assert maps.energy.shape == (17, 60, 80) and maps.energy.dtype == np.float32
    assert maps.energy.min() >= 0.0 and maps.energy.max() <= 1.0
    assert maps.bins.max() == N_BINS - 1, "noise saturates some texture filters"
    np.testing.assert_array_equal(to_bins(np.array([0.0, 0.0667, 0.5, 0.999, 1.0])), [0, 1, 7, 14, 14])


def test_rotating_the_image_by_90_degrees_swaps_edge_channels() -> None:
    rgb = cv2.cvtColor(np.random.default_rng(1).integers(0, 256, (64, 64), dtype=np.uint8), cv2.COLOR_GRAY2RGB)
    rgb = cv2.GaussianBlur(rgb, (5, 5), 1.5)
    maps = filter_maps(rgb)
    turned = filter_maps(np.ascontiguousarray(np.rot90(rgb)))  # a quarter turn counter-clockwise on screen
    inner = (slice(4, -4), slice(4, -4))
    # Turning the image by 90° turns every edge by 90°: edge.000 of the turned image is edge.090 of the original.
    np.testing.assert_allclose(np.rot90(maps.energy[-6 + 3])[inner], turned.energy[-6][inner], atol=1e-5)


def test_compiled_clip_and_bin_gives_numpys_bits() -> None:
    """One fused pass against np.clip then to_bins, bin edges included (k/15 and k/255 · 17 energies)."""
    from app.core.features.image_filters import _clip_and_bin

    rng = np.random.default_rng(0)
    energy = rng.uniform(-0.2, 1.2, (17, 40, 50)).astype(np.float32)
    energy[0, 0, :16] = np.arange(16, dtype=np.float32) / 15
    energy[1].reshape(-1)[:256] = np.arange(256, dtype=np.float32) / 255
    expected_energy = np.clip(energy, 0.0, 1.0)
    expected_bins = to_bins(expected_energy)
    bins = _clip_and_bin(energy, 15)
    np.testing.assert_array_equal(bins, expected_bins)
    np.testing.assert_array_equal(energy, expected_energy)  # clipped in place
