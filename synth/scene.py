"""A table scene in MuJoCo: the model built from drawn objects and looks, the drop, and the settle.

World frame: z up, metres, the table the plane z = 0 (a MuJoCo plane: mesh-on-box contact rocked objects in a
prototype; on a plane with ``multiccd`` they rest). 1–3 objects start above the table at random orientations,
their bounding spheres apart, and fall; the scene is **settled** when no object's pose changes by more than
``settle_move_m`` / ``settle_turn_rad`` over ``settle_check_s`` twice running (velocities alone never fell below
1e-3 in the prototype: contacts keep them jittering), or after ``settle_max_s``. Contacts have torsional and
rolling friction so that round things stop rolling, and the free joints a little damping so that a curved hull
stops rocking.

The model has one camera, ``sensor``; :func:`set_camera` points it and gives it its intrinsics after the settle
(the camera is drawn around where the objects came to rest).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from functools import lru_cache

os.environ.setdefault("MUJOCO_GL", "egl")  # headless (EGL); read when mujoco is first imported

import cv2
import mujoco
import numpy as np
from numpy.typing import NDArray

from synth.camera import Camera
from synth.library import ObjectInstance
from synth.meshes import TriMesh
from synth.settings import PhysicsSettings
from synth.shapes import Primitive

CAMERA = "sensor"
TEXTURE_PX = 256
#: The offscreen buffer every model gets: the largest preset (1280 × 720, 1024 × 1024) fits.
BUFFER_PX = (1280, 1024)
_GEOM = {"box": mujoco.mjtGeom.mjGEOM_BOX, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
         "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE}  # fmt: skip


class SceneError(RuntimeError):
    """A scene MuJoCo could not build or simulate (the frame is drawn again from its next attempt's seed)."""


@dataclass(frozen=True)
class Light:
    directional: bool
    pos: tuple[float, float, float]
    dir: tuple[float, float, float]
    diffuse: float
    specular: float
    castshadow: bool


@dataclass(frozen=True)
class Look:
    """The table's colours and texture (a builtin name or a PNG path), texture repeats per metre, the headlight's
    ambient and diffuse levels and the lights."""

    table_rgb: tuple[tuple[float, float, float], tuple[float, float, float]]
    table_texture: str
    texrepeat: float
    ambient: float
    headlight: float
    lights: tuple[Light, ...] = field(default_factory=tuple)


def draw_look(rng: np.random.Generator, textures: list[str]) -> Look:
    """Random table and lighting: 1–3 lights from 40–90° above the table, each directional or a spot, sharing with
    the headlight a diffuse budget of 0.55–1 (more washed white tables out); only the first may cast shadows (each
    shadow is another render pass)."""

    def colour(low: float, high: float) -> tuple[float, float, float]:
        base = rng.uniform(low, high)
        return tuple(float(np.clip(base + rng.uniform(-0.12, 0.12), 0, 1)) for _ in range(3))  # type: ignore[return-value]

    choices = ["flat", "checker", "gradient", "noise", *textures]
    count = int(rng.integers(1, 4))
    shares = rng.uniform(0.55, 1.0) * rng.dirichlet(np.ones(count + 1))  # the headlight's, then each light's
    lights = []
    for k in range(count):
        elevation, azimuth = math.radians(rng.uniform(40, 90)), rng.uniform(0, 2 * math.pi)
        towards = -np.array([math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth),
                             math.sin(elevation)])  # fmt: skip
        pos = -towards * rng.uniform(1.0, 2.5)
        lights.append(Light(bool(rng.random() < 0.5), tuple(pos), tuple(towards), float(shares[k + 1]),
                            float(rng.uniform(0.05, 0.3)), bool(k == 0 and rng.random() < 0.7)))  # fmt: skip
    return Look(
        table_rgb=(colour(0.1, 0.95), colour(0.1, 0.95)),
        table_texture=choices[int(rng.integers(len(choices)))],
        texrepeat=float(rng.uniform(1.0, 8.0)),
        ambient=float(rng.uniform(0.05, 0.25)),
        headlight=float(shares[0]),
        lights=tuple(lights),
    )


@lru_cache(maxsize=64)
def _image_pixels(path: str) -> bytes:
    """A texture image as RGB bytes of TEXTURE_PX², read and shrunk once per process (the largest of robosuite's
    are 1450² and took ~0.1 s a frame to decode and upload)."""
    image = cv2.imread(path, cv2.IMREAD_COLOR)
    if image is None:
        raise SceneError(f"cannot read the texture image {path}")
    image = cv2.resize(image, (TEXTURE_PX, TEXTURE_PX), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(image[:, :, ::-1]).tobytes()


RGB = tuple[float, float, float]


def _texture(spec: mujoco.MjSpec, name: str, kind: str, rgb: tuple[RGB, RGB], texture_type: mujoco.mjtTexture) -> None:
    if kind.endswith(".png"):
        faces = 6 if texture_type == mujoco.mjtTexture.mjTEXTURE_CUBE else 1  # a cube's six faces, stacked
        texture = spec.add_texture(name=name, type=texture_type, width=TEXTURE_PX, height=TEXTURE_PX * faces,
                                   nchannel=3)  # fmt: skip
        texture.data = _image_pixels(kind) * faces
        return
    builtin = {"flat": mujoco.mjtBuiltin.mjBUILTIN_FLAT, "noise": mujoco.mjtBuiltin.mjBUILTIN_FLAT,
               "checker": mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
               "gradient": mujoco.mjtBuiltin.mjBUILTIN_GRADIENT}[kind]  # fmt: skip
    texture = spec.add_texture(name=name, type=texture_type, builtin=builtin, rgb1=list(rgb[0]), rgb2=list(rgb[1]),
                               width=128, height=128)  # fmt: skip
    if kind == "noise":
        texture.mark = mujoco.mjtMark.mjMARK_RANDOM
        texture.random = 0.05
        texture.markrgb = list(rgb[1])


def _material(
    spec: mujoco.MjSpec, name: str, texture: str, repeat: float, rgba: tuple[float, ...], specular: float
) -> None:
    material = spec.add_material(name=name, rgba=list(rgba), texrepeat=[repeat, repeat], texuniform=True)
    material.specular = specular
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = texture


def quat_random(rng: np.random.Generator) -> NDArray[np.float64]:
    """A rotation uniform over SO(3), as (w, x, y, z)."""
    q = rng.standard_normal(4)
    return q / np.linalg.norm(q)


def build_model(
    objects: list[ObjectInstance], look: Look, physics: PhysicsSettings, rng: np.random.Generator
) -> mujoco.MjModel:
    """The compiled scene: table, lights, the objects at their drop poses (drawn from ``rng``), camera ``sensor``."""
    spec = mujoco.MjSpec()
    spec.option.timestep = physics.timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_MULTICCD
    spec.stat.extent = 1.0  # so that znear/zfar below are metres
    spec.visual.map.znear, spec.visual.map.zfar = 0.02, 10.0
    spec.visual.global_.offwidth, spec.visual.global_.offheight = BUFFER_PX
    spec.visual.quality.shadowsize, spec.visual.quality.offsamples = physics.shadow_px, physics.multisamples
    spec.visual.headlight.ambient = [look.ambient] * 3
    spec.visual.headlight.diffuse = [look.headlight] * 3
    spec.visual.headlight.specular = [0.05] * 3
    _texture(spec, "table", look.table_texture, look.table_rgb, mujoco.mjtTexture.mjTEXTURE_2D)
    _material(spec, "table", "table", look.texrepeat, (1, 1, 1, 1), 0.1)
    world = spec.worldbody
    friction = [1.0, physics.torsional_friction, physics.rolling_friction]
    world.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2.0, 2.0, 0.05], material="table", friction=friction,
                   condim=6)  # fmt: skip
    for light in look.lights:
        kind = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL if light.directional else mujoco.mjtLightType.mjLIGHT_SPOT
        world.add_light(type=kind, pos=list(light.pos), dir=list(light.dir), diffuse=[light.diffuse] * 3,
                        specular=[light.specular] * 3, castshadow=light.castshadow, cutoff=60.0)  # fmt: skip
    world.add_camera(name=CAMERA, pos=[0, 0, 1], quat=[1, 0, 0, 0])
    placed: list[tuple[NDArray[np.float64], float]] = []
    for k, item in enumerate(objects):
        radius = float(np.linalg.norm(item.shape.surface.extents) / 2)
        for _ in range(30):
            r, a = physics.drop_radius_m * math.sqrt(rng.random()), rng.uniform(0, 2 * math.pi)
            xy = np.array([r * math.cos(a), r * math.sin(a)])
            if all(np.linalg.norm(xy - p[:2]) >= radius + pr for p, pr in placed):
                break
        z = radius + physics.drop_gap_m
        for p, pr in placed:  # still overlapping someone after 30 tries: start above them
            if np.linalg.norm(xy - p[:2]) < radius + pr:
                z = max(z, p[2] + pr + radius + physics.drop_gap_m)
        placed.append((np.array([xy[0], xy[1], z]), radius))
        body = world.add_body(name=f"object{k}", pos=[xy[0], xy[1], z], quat=list(quat_random(rng)))
        body.add_freejoint().damping = physics.damping
        sides = item.shape.surface.extents
        body.explicitinertial = True
        body.ipos, body.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]  # (unset, MjSpec took the body's position)
        body.mass = item.mass_kg
        body.inertia = [item.mass_kg / 12 * (sides[(i + 1) % 3] ** 2 + sides[(i + 2) % 3] ** 2) for i in range(3)]
        material = ""
        if item.texture is not None:
            _texture(spec, f"tex{k}", item.texture, item.texture_rgb, mujoco.mjtTexture.mjTEXTURE_CUBE)
            _material(spec, f"mat{k}", f"tex{k}", float(rng.uniform(5, 40)), (1, 1, 1, 1), float(rng.uniform(0, 0.5)))
            material = f"mat{k}"
        geom_friction = [item.friction, physics.torsional_friction, physics.rolling_friction]
        rgba = [1.0, 1.0, 1.0, 1.0] if material else list(item.rgba)  # a geom's colour tints its texture
        for j, piece in enumerate(item.shape.collision):
            common = {"rgba": rgba, "friction": geom_friction, "condim": 6, "material": material}
            if isinstance(piece, Primitive):
                body.add_geom(type=_GEOM[piece.kind], size=list(piece.size) + [0.0] * (3 - len(piece.size)),
                              pos=list(piece.pos), quat=list(piece.quat), **common)  # fmt: skip
            else:
                mesh = spec.add_mesh(name=f"o{k}p{j}", uservert=piece.vertices.ravel().tolist(),
                                     userface=piece.faces.ravel().tolist())  # fmt: skip
                mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
                body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"o{k}p{j}", **common)
    try:
        return spec.compile()
    except ValueError as error:  # MuJoCo's compile errors (a degenerate hull, …)
        raise SceneError(f"MuJoCo could not compile the scene: {error}") from None


def _poses(model: mujoco.MjModel, data: mujoco.MjData) -> NDArray[np.float64]:
    free = [model.jnt_qposadr[j] for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    return np.array([data.qpos[a : a + 7] for a in free]).reshape(-1, 7)


@dataclass(frozen=True)
class SettleReport:
    seconds: float
    settled: bool


def settle(model: mujoco.MjModel, data: mujoco.MjData, physics: PhysicsSettings) -> SettleReport:
    """Step until the objects rest (see the module docstring); :class:`SceneError` if the simulation blows up."""
    steps = max(1, round(physics.settle_check_s / physics.timestep_s))
    previous = _poses(model, data)
    calm, elapsed = 0, 0.0
    while elapsed < physics.settle_max_s:
        mujoco.mj_step(model, data, nstep=steps)
        elapsed += steps * physics.timestep_s
        now = _poses(model, data)
        if not np.isfinite(now).all() or data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
            raise SceneError("the simulation became unstable while settling")
        move = np.linalg.norm(now[:, :3] - previous[:, :3], axis=1).max(initial=0.0)
        dots = np.clip(np.abs(np.einsum("nk,nk->n", now[:, 3:], previous[:, 3:])), 0.0, 1.0)
        turn = (2 * np.arccos(dots)).max(initial=0.0)
        calm = calm + 1 if move < physics.settle_move_m and turn < physics.settle_turn_rad else 0
        previous = now
        if calm >= 2 and elapsed >= physics.settle_min_s:
            return SettleReport(round(elapsed, 6), True)
    return SettleReport(round(elapsed, 6), False)


def object_surfaces(model: mujoco.MjModel, data: mujoco.MjData, objects: list[ObjectInstance]) -> list[TriMesh]:
    """Each object's surface mesh in world at its current pose."""
    surfaces = []
    for k, item in enumerate(objects):
        body = model.body(f"object{k}").id
        surfaces.append(item.shape.surface.transformed(data.xmat[body].reshape(3, 3), data.xpos[body]))
    return surfaces


def set_camera(model: mujoco.MjModel, data: mujoco.MjData, camera: Camera) -> None:
    """Point camera ``sensor`` as ``camera`` and give it its intrinsics (MuJoCo's sensor model: lengths on a
    sensor of 1 mm pixels)."""
    cam = model.camera(CAMERA).id
    model.cam_pos[cam] = camera.position
    model.cam_quat[cam] = camera.mujoco_quat()
    pixel = 1e-3
    model.cam_resolution[cam] = [camera.width, camera.height]
    model.cam_sensorsize[cam] = [camera.width * pixel, camera.height * pixel]
    ppx, ppy = camera.mujoco_principal_pixel()
    model.cam_intrinsic[cam] = [camera.fx * pixel, camera.fy * pixel, ppx * pixel, ppy * pixel]
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
