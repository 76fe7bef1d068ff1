"""A structured-light depth sensor's errors, applied to a rendered camera-z image, and a colour camera's (numpy,
OpenCV for the blur and resize).

Depth (metres, camera z; NaN = no measurement), in this order:

1. **projector shadow** — the projector sits ``baseline_m`` beside the camera, so surfaces it cannot light beside a
   near edge have no depth: a pixel is lost when a pixel on its shadow side has a projector column
   ``u − side·d`` (d = f·b/z, the disparity in pixels) at or beyond its own;
2. **depth edges** — pixels next to a jump of more than ``edge_jump_m`` + ``edge_jump_per_m``·z, dilated by
   ``edge_dilate_px``, each lost with probability ``edge_drop_probability``;
3. **dark surfaces** — the pattern is not seen on dark colours: a pixel of luminance Y (0–255) below
   ``dark_luminance`` is lost with probability up to ``dark_drop_probability`` (all of it below half that);
4. **blobs** — a few random discs lost (specular spots, interference): ``blobs_per_megapixel``;
5. **axial noise** — Gaussian, σ(z) = scale·(``axial_base_m`` + ``axial_quadratic_per_m``·(z − 0.4 m)²)
   (Nguyen, Izadi & Lovell 2012, Kinect v1), partly correlated over ``correlation_px``;
6. **quantisation** — disparity rounded to the sensor's step, so the depth step grows as z²·step/(f·b);
7. **range** — outside the preset's [min, max] depth, nothing.

Colour: a Gaussian blur of σ drawn in ``rgb_blur_px`` (optics; it also softens the renderer's aliasing) and
Gaussian pixel noise of ``rgb_noise_levels`` grey levels.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from synth.camera import CameraPreset


@dataclass(frozen=True)
class NoiseSettings:
    """The parameters of the model in the module docstring (metres, pixels, probabilities)."""

    axial_base_m: float = 0.0012
    axial_quadratic_per_m: float = 0.0019
    correlated_fraction: float = 0.5
    correlation_px: int = 8
    edge_jump_m: float = 0.01
    edge_jump_per_m: float = 0.01
    edge_dilate_px: int = 1
    edge_drop_probability: float = 0.7
    dark_luminance: float = 40.0
    dark_drop_probability: float = 0.85
    blobs_per_megapixel: float = 6.0
    blob_radius_px: tuple[float, float] = (2.0, 7.0)
    rgb_blur_px: tuple[float, float] = (0.3, 0.8)
    rgb_noise_levels: float = 2.0

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def axial_sigma_m(z_m: NDArray[np.float64], settings: NoiseSettings, scale: float = 1.0) -> NDArray[np.float64]:
    """The axial noise's standard deviation at camera z ``z_m``, metres."""
    return scale * (settings.axial_base_m + settings.axial_quadratic_per_m * (np.asarray(z_m) - 0.4) ** 2)


def projector_shadow(z_m: NDArray[np.float64], focal_px: float, baseline_m: float, side: int) -> NDArray[np.bool_]:
    """(H, W) pixels the projector cannot light (step 1); ``z_m`` NaN or 0 where the render saw nothing."""
    valid = np.isfinite(z_m) & (z_m > 0)
    disparity = np.where(valid, focal_px * baseline_m / np.where(valid, z_m, 1.0), 0.0)
    if side < 0:
        disparity = disparity[:, ::-1]
    column = np.arange(disparity.shape[1], dtype=np.float64)[None, :]
    projector = column - disparity
    # The smallest projector column of any pixel to the right of each pixel (inf past the edge).
    ahead = np.minimum.accumulate(projector[:, ::-1], axis=1)[:, ::-1]
    ahead = np.concatenate([ahead[:, 1:], np.full((len(ahead), 1), np.inf)], axis=1)
    shadow = ahead < projector + 0.5  # a nearer pixel's near edge (half a pixel on) casts onto this one
    return (shadow[:, ::-1] if side < 0 else shadow) & valid


def depth_edges(z_m: NDArray[np.float64], settings: NoiseSettings) -> NDArray[np.bool_]:
    """(H, W) pixels beside a depth jump (step 2's candidates)."""
    z = np.where(np.isfinite(z_m), z_m, 0.0)
    limit = settings.edge_jump_m + settings.edge_jump_per_m * z
    edge = np.zeros(z.shape, dtype=bool)
    jump_x = np.abs(np.diff(z, axis=1)) > np.minimum(limit[:, 1:], limit[:, :-1])
    jump_y = np.abs(np.diff(z, axis=0)) > np.minimum(limit[1:], limit[:-1])
    edge[:, 1:] |= jump_x
    edge[:, :-1] |= jump_x
    edge[1:] |= jump_y
    edge[:-1] |= jump_y
    if settings.edge_dilate_px > 0:
        size = 2 * settings.edge_dilate_px + 1
        edge = cv2.dilate(edge.astype(np.uint8), np.ones((size, size), np.uint8)).astype(bool)
    return edge


def _correlated_field(rng: np.random.Generator, shape: tuple[int, int], cell_px: int) -> NDArray[np.float64]:
    coarse = rng.standard_normal((shape[0] // cell_px + 2, shape[1] // cell_px + 2))
    field = cv2.resize(coarse, (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)
    return (field - field.mean()) / max(float(field.std()), 1e-9)


def add_depth_noise(
    z_m: NDArray[np.floating],
    rgb: NDArray[np.uint8],
    preset: CameraPreset,
    focal_px: float,
    settings: NoiseSettings,
    rng: np.random.Generator,
) -> NDArray[np.float32]:
    """The sensor's view (H, W) float32 metres, NaN = missing, of the clean camera-z image ``z_m`` (H, W; NaN or 0
    where nothing was rendered) of a scene whose colour image is ``rgb`` (H, W, 3)."""
    z = np.asarray(z_m, dtype=np.float64)
    height, width = z.shape
    missing = ~(np.isfinite(z) & (z > 0))
    missing |= projector_shadow(z, focal_px, preset.baseline_m, preset.shadow_side)
    missing |= depth_edges(z, settings) & (rng.random(z.shape) < settings.edge_drop_probability)
    luminance = rgb.astype(np.float64) @ np.array([0.299, 0.587, 0.114])
    half = settings.dark_luminance / 2
    dark = settings.dark_drop_probability * np.clip((settings.dark_luminance - luminance) / half, 0.0, 1.0)
    missing |= rng.random(z.shape) < dark
    blobs = rng.poisson(settings.blobs_per_megapixel * height * width / 1e6)
    if blobs:
        centres = rng.random((blobs, 2)) * [width, height]
        radii = rng.uniform(*settings.blob_radius_px, blobs)
        rows, cols = np.mgrid[0:height, 0:width]
        for (cu, cv), r in zip(centres, radii, strict=True):
            box = (slice(max(0, int(cv - r)), int(cv + r) + 1), slice(max(0, int(cu - r)), int(cu + r) + 1))
            missing[box] |= (cols[box] - cu) ** 2 + (rows[box] - cv) ** 2 <= r * r
    c = settings.correlated_fraction
    unit = np.sqrt(1 - c) * rng.standard_normal(z.shape, dtype=np.float32) + np.sqrt(c) * _correlated_field(
        rng, z.shape, settings.correlation_px
    )
    filled = np.where(missing, 1.0, z)
    noisy = filled + axial_sigma_m(filled, settings, preset.noise_scale) * unit
    fb = focal_px * preset.baseline_m
    disparity = np.round(fb / np.maximum(noisy, 1e-3) / preset.disparity_step_px) * preset.disparity_step_px
    quantised = np.divide(fb, disparity, out=np.full_like(disparity, np.nan), where=disparity > 0)
    missing |= ~((quantised >= preset.min_depth_m) & (quantised <= preset.max_depth_m))
    return np.where(missing, np.nan, quantised).astype(np.float32)


def add_rgb_noise(rgb: NDArray[np.uint8], settings: NoiseSettings, rng: np.random.Generator) -> NDArray[np.uint8]:
    """The colour camera's view (H, W, 3) uint8 of the rendered ``rgb``: blurred, then noisy."""
    sigma = rng.uniform(*settings.rgb_blur_px)
    blurred = cv2.GaussianBlur(rgb.astype(np.float32), (0, 0), sigmaX=sigma)
    noisy = blurred + settings.rgb_noise_levels * rng.standard_normal(rgb.shape, dtype=np.float32)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
