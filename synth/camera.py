"""Depth cameras: presets, a random pose looking at the table, and the pinhole projection (numpy only).

Frames (right-handed, metres): **world** z up with the table the plane z = 0; **camera optical** x right, y down,
z forward along the view. A :class:`Camera`'s ``rotation`` holds the optical axes as columns in world and
``position`` its centre, so ``p_world = rotation @ p_camera + position``. Pixels (u, v) = (x, y) run right and down
from the top-left pixel's centre; ``u = fx·x/z + cx``.

Presets (intrinsics jittered per frame: focal length ±``focal_jitter``, principal point ±``principal_jitter_px``):

* ``kinect_v1`` — 640×480, fx ≈ 525 (the Cornell camera; structured light, 7.5 cm baseline, ⅛-pixel disparity);
* ``realsense_d435_640`` / ``realsense_d435_1280`` — 640×480 at fx ≈ 615 and 1280×720 at fx ≈ 920 (the colour
  stream's; active stereo, 5 cm baseline);
* ``jacquard_top`` — 1024×1024 seen from straight above (at most 5° off), fx ≈ 1240 (a 45° view; Jacquard publishes
  no intrinsics), lighter noise.

MuJoCo's camera looks along its −z with +y up (x_mj = x, y_mj = −y, z_mj = −z of the optical frame), and takes the
principal point as an offset from the image centre that was measured here (a rendered sphere's centroid) to be
``((W − 1)/2 − cx, cy − (H − 1)/2)`` pixels: :meth:`Camera.mujoco_principal_pixel`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class CameraPreset:
    """A camera model: image size (pixels), nominal focal length (pixels, fx = fy), per-frame jitter, an optional
    tilt limit (degrees off straight down) tighter than the engine's, and the depth sensor's noise parameters
    (:mod:`synth.noise`): projector/stereo baseline (metres), disparity step (pixels), working range (metres),
    the side its shadows fall on (+1 left of near edges, −1 right), and a scale on the axial noise; ``clean_depth``:
    a simulator's camera, whose depth is the rendered one, with no sensor model."""

    name: str
    width: int
    height: int
    focal_px: float
    focal_jitter: float = 0.03
    principal_jitter_px: float = 4.0
    tilt_max_deg: float | None = None
    baseline_m: float = 0.075
    disparity_step_px: float = 0.125
    min_depth_m: float = 0.4
    max_depth_m: float = 4.0
    shadow_side: int = 1
    noise_scale: float = 1.0
    clean_depth: bool = False

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


PRESETS: dict[str, CameraPreset] = {
    p.name: p
    for p in (
        CameraPreset("kinect_v1", 640, 480, 525.0),
        CameraPreset("realsense_d435_640", 640, 480, 615.0, baseline_m=0.05, disparity_step_px=0.08,
                     min_depth_m=0.2),
        CameraPreset("realsense_d435_1280", 1280, 720, 920.0, principal_jitter_px=6.0, baseline_m=0.05,
                     disparity_step_px=0.08, min_depth_m=0.28),
        CameraPreset("jacquard_top", 1024, 1024, 1240.0, tilt_max_deg=5.0, baseline_m=0.1,
                     disparity_step_px=0.0625, min_depth_m=0.3, noise_scale=0.5),
        # The simulated Baxter's head camera (clients/baxter_sim/scene.py): 640 × 480 at fovy 45°, exact intrinsics,
        # the renderer's own depth. Never in the default mix: ask for it with --cameras baxter_sim_head.
        CameraPreset("baxter_sim_head", 640, 480, 240.0 / math.tan(math.radians(22.5)), focal_jitter=0.0,
                     principal_jitter_px=0.0, clean_depth=True),
    )
}  # fmt: skip


def rotation_to_quat_wxyz(rotation: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternion (w, x, y, z), w ≥ 0, of a 3×3 rotation matrix (Shepperd's method)."""
    r = np.asarray(rotation, dtype=np.float64)
    trace = np.trace(r)
    candidates = np.array([trace, r[0, 0], r[1, 1], r[2, 2]])
    k = int(np.argmax(candidates))
    if k == 0:
        w = math.sqrt(1.0 + trace) / 2
        q = np.array([w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w)])
    else:
        i, j, m = k - 1, k % 3, (k + 1) % 3
        x = math.sqrt(1.0 + r[i, i] - r[j, j] - r[m, m]) / 2
        q = np.zeros(4)
        q[1 + i] = x
        q[0] = (r[m, j] - r[j, m]) / (4 * x)
        q[1 + j] = (r[j, i] + r[i, j]) / (4 * x)
        q[1 + m] = (r[m, i] + r[i, m]) / (4 * x)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


@dataclass(frozen=True, eq=False)
class Camera:
    """A posed pinhole camera: ``preset`` name, ``width``/``height`` pixels, ``fx, fy, cx, cy`` pixels,
    ``rotation`` (3, 3) optical axes in world as columns, ``position`` (3,) world metres."""

    preset: CameraPreset
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    rotation: NDArray[np.float64]
    position: NDArray[np.float64]

    @property
    def intrinsics(self) -> tuple[float, float, float, float]:
        return (self.fx, self.fy, self.cx, self.cy)

    def to_camera(self, points_world: NDArray[np.float64]) -> NDArray[np.float64]:
        """World points (n, 3) in the optical frame (n, 3)."""
        return (np.asarray(points_world) - self.position) @ self.rotation

    def project(self, points_world: NDArray[np.float64]) -> NDArray[np.float64]:
        """World points (n, 3) → (n, 3) of pixel u, pixel v and camera z (metres)."""
        p = self.to_camera(points_world)
        return np.column_stack([self.fx * p[:, 0] / p[:, 2] + self.cx, self.fy * p[:, 1] / p[:, 2] + self.cy, p[:, 2]])

    def camera_to_world(self) -> NDArray[np.float64]:
        """4 × 4 transform from the optical frame to world."""
        transform = np.eye(4)
        transform[:3, :3] = self.rotation
        transform[:3, 3] = self.position
        return transform

    def mujoco_quat(self) -> NDArray[np.float64]:
        """(w, x, y, z) of MuJoCo's camera frame (x right, y up, looking along −z) in world."""
        return rotation_to_quat_wxyz(self.rotation @ np.diag([1.0, -1.0, -1.0]))

    def mujoco_principal_pixel(self) -> tuple[float, float]:
        return ((self.width - 1) / 2 - self.cx, self.cy - (self.height - 1) / 2)


def look_at(position: NDArray[np.float64], target: NDArray[np.float64], roll_rad: float) -> NDArray[np.float64]:
    """Optical axes (columns) of a camera at ``position`` looking at ``target`` (world), turned ``roll_rad`` about its
    view; at zero roll the image's x runs along world +x as nearly as it can."""
    z = target - position
    z /= np.linalg.norm(z)
    hint = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = hint - (hint @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = math.cos(roll_rad), math.sin(roll_rad)
    return np.column_stack([c * x + s * y, -s * x + c * y, z])


def draw_camera(
    rng: np.random.Generator,
    target_world: NDArray[np.float64],
    preset: CameraPreset,
    *,
    distance_m: tuple[float, float],
    tilt_max_deg: float,
    roll_max_deg: float,
) -> Camera:
    """A camera of ``preset`` with jittered intrinsics (rounded to 1/1000 pixel, as written to ``intrinsics.csv``),
    ``distance_m`` from ``target_world`` (uniform), its view tilted off straight down by up to ``tilt_max_deg``
    (the preset's limit if tighter; uniform over the cap's solid angle), from a uniform azimuth, rolled uniformly
    within ±``roll_max_deg``."""
    focal = preset.focal_px * (1.0 + rng.uniform(-preset.focal_jitter, preset.focal_jitter))
    fx = round(focal, 3)
    fy = round(focal * (1.0 + rng.uniform(-0.003, 0.003)), 3)
    jitter = preset.principal_jitter_px
    cx = round((preset.width - 1) / 2 + rng.uniform(-jitter, jitter), 3)
    cy = round((preset.height - 1) / 2 + rng.uniform(-jitter, jitter), 3)
    tilt_max = math.radians(min(tilt_max_deg, preset.tilt_max_deg if preset.tilt_max_deg is not None else 90.0))
    tilt = math.acos(1.0 - rng.random() * (1.0 - math.cos(tilt_max)))
    azimuth = rng.uniform(0.0, 2 * math.pi)
    distance = rng.uniform(*distance_m)
    direction = [math.sin(tilt) * math.cos(azimuth), math.sin(tilt) * math.sin(azimuth), math.cos(tilt)]
    offset = distance * np.array(direction)
    position = np.asarray(target_world, dtype=np.float64) + offset
    roll = math.radians(rng.uniform(-roll_max_deg, roll_max_deg))
    rotation = look_at(position, np.asarray(target_world, dtype=np.float64), roll)
    return Camera(preset, preset.width, preset.height, fx, fy, cx, cy, rotation, position)
