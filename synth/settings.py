"""What decides a dataset's bytes: the engine's settings, recorded in each dataset's ``dataset.json`` (numpy-free
plain data; lengths in metres, angles in degrees, times in seconds)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from synth.camera import PRESETS
from synth.collision import GripperGeometry
from synth.labels import LabelSettings
from synth.noise import NoiseSettings


@dataclass(frozen=True)
class PhysicsSettings:
    """Simulation and settling (seconds, metres, radians); ``drop_radius_m``: how far from the table's centre
    objects are dropped; ``damping``: the free joints' (N·s/m and N·m·s/rad: a little drag, so that objects resting
    on a curved hull stop rocking; 40 of 40 scenes settled with it against 35 without); ``shadow_px``/
    ``multisamples``: the renderer's shadow map and anti-aliasing."""

    timestep_s: float = 0.002
    settle_check_s: float = 0.05
    settle_move_m: float = 1e-4
    settle_turn_rad: float = 3e-3
    settle_min_s: float = 0.3
    settle_max_s: float = 3.0
    drop_radius_m: float = 0.1
    drop_gap_m: float = 0.005
    torsional_friction: float = 0.005
    rolling_friction: float = 0.0002
    damping: float = 1e-3
    shadow_px: int = 1024
    multisamples: int = 0

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


#: How often each camera preset is drawn by default (Kinect v1 most: Cornell's camera).
CAMERA_WEIGHTS = {"kinect_v1": 0.4, "realsense_d435_640": 0.25, "realsense_d435_1280": 0.2, "jacquard_top": 0.15}


@dataclass(frozen=True)
class EngineSettings:
    """Everything that decides a dataset's bytes (recorded in its ``dataset.json``). Lengths in metres, angles in
    degrees. ``library_fingerprint``: when set, a worker whose object library differs refuses to run."""

    seed: int = 0
    first_number: int = 100000
    name: str = "synth"
    sources: tuple[str, ...] = ("shapes", "pybullet", "robosuite")
    user_objects: str | None = None
    objects_per_frame: tuple[int, int] = (1, 3)
    cameras: tuple[str, ...] = tuple(CAMERA_WEIGHTS)
    camera_weights: tuple[float, ...] = tuple(CAMERA_WEIGHTS.values())
    distance_m: tuple[float, float] = (0.5, 1.2)
    tilt_max_deg: float = 30.0
    roll_max_deg: float = 180.0
    target_jitter_m: float = 0.03
    gripper: str = "rethink_electric"
    min_positives: int = 1
    max_attempts: int = 4
    labels: LabelSettings = field(default_factory=LabelSettings)
    noise: NoiseSettings = field(default_factory=NoiseSettings)
    physics: PhysicsSettings = field(default_factory=PhysicsSettings)
    library_fingerprint: str | None = None

    def __post_init__(self) -> None:
        unknown = [c for c in self.cameras if c not in PRESETS]
        if unknown or not self.cameras:
            raise ValueError(f"unknown camera presets {unknown}; known: {', '.join(PRESETS)}")
        weights = self.camera_weights
        if len(weights) != len(self.cameras) or min(weights) < 0 or sum(weights) <= 0:
            raise ValueError("camera_weights must give one non-negative weight per camera, not all zero")
        low, high = self.objects_per_frame
        if not 1 <= low <= high <= 8:
            raise ValueError(f"objects_per_frame must satisfy 1 <= low <= high <= 8, got {self.objects_per_frame}")
        if not 0.2 <= self.distance_m[0] <= self.distance_m[1] <= 5.0:
            raise ValueError(f"distance_m must be an increasing range within [0.2, 5] m, got {self.distance_m}")
        if not 0.0 <= self.tilt_max_deg <= 60.0:
            raise ValueError(f"tilt_max_deg must be in [0, 60], got {self.tilt_max_deg}")
        GripperGeometry.preset(self.gripper)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)
