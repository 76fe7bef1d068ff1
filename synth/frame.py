"""One frame, end to end: objects → drop and settle → camera → render → labels → noise.

Determinism (STYLE.md item 17): frame k's attempt a draws everything from
``np.random.SeedSequence(seed, spawn_key=(k, a))`` — five child streams, for the objects, the looks, the camera,
the labels and the noise — so a frame depends on nothing but (seed, k) and the settings: it can be regenerated
alone, in any process, in any order. An attempt is drawn again (a + 1) when MuJoCo cannot build or simulate it,
or when it yields fewer than ``min_positives`` positives; after ``max_attempts`` the attempt with the most
positives is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from synth.camera import PRESETS, Camera, draw_camera
from synth.collision import GripperGeometry
from synth.labels import Labels, label_scene
from synth.library import ObjectInstance, ObjectLibrary
from synth.meshes import TriMesh
from synth.noise import add_depth_noise, add_rgb_noise
from synth.settings import EngineSettings
from synth.shapes import Primitive

if TYPE_CHECKING:
    from synth.render import FrameRenderer


@dataclass(frozen=True, eq=False)
class FrameResult:
    """One frame: ``rgb`` (H, W, 3) uint8, ``depth_z`` (H, W) float32 camera z metres (NaN missing), rectangles
    ``positives``/``negatives`` (n, 5) ``[x, y, angle, opening_px, jaw_px]``, ``camera``, the largest object's id
    and what made it (``meta``, plain data)."""

    index: int
    rgb: NDArray[np.uint8]
    depth_z: NDArray[np.float32]
    positives: NDArray[np.float64]
    negatives: NDArray[np.float64]
    camera: Camera
    object_id: str
    meta: dict[str, Any]


class SettledScene(NamedTuple):
    """A frame's scene before the render: the MuJoCo ``model``/``data`` (objects at rest, camera ``sensor`` posed),
    the drawn ``objects`` and their world ``surfaces``, the ``camera``, how the settle went, and the attempt's two
    streams still unused (labels, noise)."""

    model: Any
    data: Any
    objects: list[ObjectInstance]
    surfaces: list[TriMesh]
    camera: Camera
    settle_s: float
    settled: bool
    rng_labels: np.random.Generator
    rng_noise: np.random.Generator


class FrameEngine:
    """Makes frames of one :class:`EngineSettings`; holds the process's object library and renderer."""

    def __init__(self, settings: EngineSettings) -> None:
        import cv2
        from threadpoolctl import ThreadpoolController

        # One thread each for BLAS and OpenCV: frames run in parallel as processes, and a BLAS pool spinning on a
        # busy machine made the (grasps × points) products of the labels 12 times slower (0.39 → 0.20 s a frame).
        cv2.setNumThreads(1)
        self._threads = ThreadpoolController()
        self.settings = settings
        self.physics = settings.physics
        user = Path(settings.user_objects) if settings.user_objects else None
        self.library = ObjectLibrary(settings.sources, user)
        if settings.library_fingerprint and settings.library_fingerprint != self.library.fingerprint():
            raise RuntimeError(
                f"this process's object library ({self.library.fingerprint()}) differs from the one the run was "
                f"planned with ({settings.library_fingerprint}): install the same pybullet/robosuite and give the "
                "same --objects folder everywhere"
            )
        self.gripper = GripperGeometry.preset(settings.gripper)
        self._renderer = None

    @property
    def renderer(self) -> FrameRenderer:
        if self._renderer is None:
            from synth.render import FrameRenderer

            self._renderer = FrameRenderer()
        return self._renderer

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def frame(self, index: int) -> FrameResult:
        """Frame ``index`` of the run (see the module docstring)."""
        from synth.scene import SceneError

        best: FrameResult | None = None
        failures: list[str] = []
        for attempt in range(self.settings.max_attempts):
            try:
                with self._threads.limit(limits=1, user_api="blas"):
                    result = self._attempt(index, attempt)
            except SceneError as error:
                failures.append(f"attempt {attempt}: {error}")
                continue
            result.meta["failed_attempts"] = failures
            if best is None or len(result.positives) > len(best.positives):
                best = result
            if len(result.positives) >= self.settings.min_positives:
                break
        if best is None:
            raise RuntimeError(f"frame {index}: every attempt failed: {'; '.join(failures)}")
        return best

    def scene(self, index: int, attempt: int) -> SettledScene:
        """Attempt ``attempt`` of frame ``index`` up to the render: objects dropped and settled, the camera posed."""
        from synth.scene import build_model, draw_look, mujoco, object_surfaces, set_camera, settle

        s = self.settings
        streams = np.random.SeedSequence(s.seed, spawn_key=(index, attempt)).spawn(5)
        rng_objects, rng_look, rng_camera, rng_labels, rng_noise = (np.random.default_rng(x) for x in streams)
        count = int(rng_objects.integers(s.objects_per_frame[0], s.objects_per_frame[1] + 1))
        objects = [self.library.draw(rng_objects) for _ in range(count)]
        look = draw_look(rng_look, self.library.table_textures)
        model = build_model(objects, look, self.physics, rng_objects)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        report = settle(model, data, self.physics)
        surfaces = object_surfaces(model, data, objects)
        centres = np.array([m.vertices.mean(axis=0) for m in surfaces])
        target = np.array([*centres[:, :2].mean(axis=0), 0.0])
        target[:2] += rng_camera.normal(0.0, s.target_jitter_m, 2)
        weights = np.asarray(s.camera_weights, dtype=np.float64)
        preset = PRESETS[s.cameras[int(rng_camera.choice(len(s.cameras), p=weights / weights.sum()))]]
        camera = draw_camera(
            rng_camera, target, preset, distance_m=s.distance_m, tilt_max_deg=s.tilt_max_deg,
            roll_max_deg=s.roll_max_deg,
        )  # fmt: skip
        set_camera(model, data, camera)
        return SettledScene(
            model, data, objects, surfaces, camera, report.seconds, report.settled, rng_labels, rng_noise
        )

    def _attempt(self, index: int, attempt: int) -> FrameResult:
        s = self.settings
        scene = self.scene(index, attempt)
        model, data, objects, camera = scene.model, scene.data, scene.objects, scene.camera
        preset = camera.preset
        rgb_clean, z_clean = self.renderer.render(model, data, camera.width, camera.height)
        labels: Labels = label_scene(scene.surfaces, camera, z_clean, self.gripper, s.labels, scene.rng_labels)
        rgb = add_rgb_noise(rgb_clean, s.noise, scene.rng_noise)
        if preset.clean_depth:  # a simulator's camera: the rendered depth, missing where nothing was rendered
            depth = np.where(np.isfinite(z_clean) & (z_clean > 0), z_clean, np.nan).astype(np.float32)
        else:
            depth = add_depth_noise(z_clean, rgb_clean, preset, camera.fx, s.noise, scene.rng_noise)
        largest = max(range(len(objects)), key=lambda k: objects[k].volume_proxy_m3)
        meta = {
            "attempt": attempt,
            "settle_s": scene.settle_s,
            "settled": scene.settled,
            "camera": {
                "preset": preset.name,
                "intrinsics": list(camera.intrinsics),
                "size": [camera.width, camera.height],
                "camera_to_world": np.round(camera.camera_to_world(), 6).tolist(),
                "tilt_deg": round(math.degrees(math.acos(min(1.0, -camera.rotation[2, 2]))), 3),
            },
            "objects": [
                {
                    "object_id": o.object_id,
                    "source": o.source,
                    "scale": round(o.scale, 8),
                    "mass_kg": round(o.mass_kg, 6),
                    "friction": round(o.friction, 4),
                    "texture": Path(o.texture).name if o.texture else None,
                    "position_m": np.round(data.xpos[model.body(f"object{k}").id], 6).tolist(),
                    "quat_wxyz": np.round(data.xquat[model.body(f"object{k}").id], 6).tolist(),
                    "primitives": _primitives(o),
                }
                for k, o in enumerate(objects)
            ],
            "label_counts": labels.counts,
            "labels_world": {
                "columns": ["x_m", "y_m", "z_m", "axis_x", "axis_y", "axis_z", "width_m"],
                "positives": np.round(labels.positive_grasps, 6).tolist(),
                "negatives": np.round(labels.negative_grasps, 6).tolist(),
            },
        }
        return FrameResult(
            index, rgb, depth, labels.positives, labels.negatives, camera, objects[largest].object_id, meta
        )


def _primitives(instance: ObjectInstance) -> list[dict] | None:
    """The object's collision pieces when every one is a MuJoCo primitive (kind, MuJoCo size, pos and quat w x y z
    in the object's frame, metres), so that another simulator can build the same solid; ``None`` for a mesh."""
    pieces = instance.shape.collision
    if not all(isinstance(piece, Primitive) for piece in pieces):
        return None
    return [
        {"kind": p.kind, "size": [round(v, 6) for v in p.size], "pos": [round(v, 6) for v in p.pos],
         "quat_wxyz": [round(v, 6) for v in p.quat]}
        for p in pieces
    ]  # fmt: skip
