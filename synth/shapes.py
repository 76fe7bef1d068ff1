"""Objects as the engine sees them, and the parametric ones it draws: boxes, cylinders, capsules, thin plates, long
thin sticks, rings and L-shapes (numpy only).

A :class:`Shape` lives in its own frame (metres, origin at its box's centre) and has two descriptions of one solid:

* ``collision`` — convex pieces MuJoCo collides: :class:`Primitive` boxes, cylinders and capsules (MuJoCo's own
  sizes: a box's half sides, a cylinder's or capsule's radius and half length along its local z), or convex
  :class:`~synth.meshes.TriMesh` parts;
* ``surface`` — a closed triangle mesh of its outside, which the labeller samples contacts on and casts rays at.

A ring's collision is a chain of capsules around its true torus surface (16 of them: the chord sits 0.8 mm inside
a 40 mm ring); everything else has the same solid in both.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from synth.meshes import TriMesh

PrimitiveKind = Literal["box", "cylinder", "capsule"]
SHAPE_KINDS = ("box", "cylinder", "capsule", "plate", "stick", "ring", "l_shape")
#: Facets around a round surface's axis: a 32-gon's face normals are at most 5.6° off the true ones.
AROUND = 32
RING_SEGMENTS = 16


@dataclass(frozen=True)
class Primitive:
    """A MuJoCo primitive geom in the object's frame: ``size`` as MuJoCo's (metres), ``pos`` (3,), ``quat`` (w, x, y,
    z)."""

    kind: PrimitiveKind
    size: tuple[float, ...]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, eq=False)
class Shape:
    """One solid: ``name`` (what kind, e.g. ``"box"`` or ``"pybullet-042"``), ``collision`` pieces and ``surface``
    mesh in the object's frame (metres), and ``size_key``, what its object id says of its size."""

    name: str
    collision: tuple[Primitive | TriMesh, ...]
    surface: TriMesh
    size_key: str


def box_mesh(half: NDArray[np.float64] | tuple[float, float, float], centre=(0.0, 0.0, 0.0)) -> TriMesh:
    """A box of half sides ``half`` (3,) centred at ``centre``, 12 outward triangles."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    faces = np.array(
        [
            [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5],  # -x, +x
            [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],  # -y, +y
            [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],  # -z, +z
        ]
    )  # fmt: skip
    return TriMesh(signs * np.asarray(half, dtype=np.float64) + np.asarray(centre, dtype=np.float64), faces)


def revolve(profile: list[tuple[float, float]], around: int = AROUND) -> TriMesh:
    """The surface of revolution about z of ``profile`` [(radius, z), …] from the bottom pole (radius 0) to the top
    pole, outward triangles."""
    angles = 2 * math.pi * np.arange(around) / around
    rings: list[NDArray[np.int64]] = []
    vertices: list[NDArray[np.float64]] = []
    count = 0
    for radius, z in profile:
        if radius == 0.0:
            vertices.append(np.array([[0.0, 0.0, z]]))
            rings.append(np.full(around, count))
            count += 1
        else:
            vertices.append(np.column_stack([radius * np.cos(angles), radius * np.sin(angles), np.full(around, z)]))
            rings.append(count + np.arange(around))
            count += around
    faces = []
    for low, high in itertools.pairwise(rings):
        a, a_next, b, b_next = low, np.roll(low, -1), high, np.roll(high, -1)
        if low[0] != low[1]:  # not a pole: the lower triangle (a, a', b') exists
            faces.append(np.column_stack([a, a_next, b_next]))
        if high[0] != high[1]:
            faces.append(np.column_stack([a, b_next, b]))
    return TriMesh(np.concatenate(vertices), np.concatenate(faces))


def cylinder_mesh(radius: float, half_length: float) -> TriMesh:
    return revolve([(0.0, -half_length), (radius, -half_length), (radius, half_length), (0.0, half_length)])


def capsule_mesh(radius: float, half_length: float, latitude: int = 8) -> TriMesh:
    """A capsule along z: a cylinder of ``half_length`` capped by hemispheres of ``radius``."""
    polar = np.linspace(0.0, math.pi / 2, latitude + 1)[1:]
    bottom = [(0.0, -half_length - radius)]
    bottom += [(radius * math.sin(p), -half_length - radius * math.cos(p)) for p in polar]
    top = [(radius * math.cos(p), half_length + radius * math.sin(p)) for p in polar[:-1]]
    return revolve([*bottom, (radius, half_length), *top, (0.0, half_length + radius)])


def torus_mesh(major: float, minor: float, around: int = AROUND, tube: int = 16) -> TriMesh:
    """A ring in the xy plane: tube radius ``minor`` around a circle of radius ``major``."""
    theta = 2 * math.pi * np.arange(around) / around
    phi = 2 * math.pi * np.arange(tube) / tube
    t, p = np.meshgrid(theta, phi, indexing="ij")
    ring = major + minor * np.cos(p)
    vertices = np.stack([ring * np.cos(t), ring * np.sin(t), minor * np.sin(p)], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(around), np.arange(tube), indexing="ij")
    a = i * tube + j
    b = ((i + 1) % around) * tube + j
    c = ((i + 1) % around) * tube + (j + 1) % tube
    d = i * tube + (j + 1) % tube
    a, b, c, d = (x.ravel() for x in (a, b, c, d))
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return TriMesh(vertices, faces)


def _quat_z_to(direction: NDArray[np.float64]) -> tuple[float, float, float, float]:
    """(w, x, y, z) of the shortest rotation taking +z to the unit ``direction``."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, direction)
    s, c = np.linalg.norm(axis), float(np.dot(z, direction))
    if s < 1e-12:
        return (1.0, 0.0, 0.0, 0.0) if c > 0 else (0.0, 1.0, 0.0, 0.0)
    half = math.atan2(s, c) / 2
    axis = axis / s * math.sin(half)
    return (math.cos(half), float(axis[0]), float(axis[1]), float(axis[2]))


def _cm(*lengths_m: float) -> str:
    return "x".join(str(round(100 * v)) for v in sorted(lengths_m, reverse=True)) + "cm"


def _box(name: str, full: NDArray[np.float64]) -> Shape:
    half = tuple(float(v) for v in full / 2)
    return Shape(name, (Primitive("box", half),), box_mesh(half), f"{name}-{_cm(*full)}")


def _cylinder(name: str, radius: float, length: float) -> Shape:
    return Shape(
        name, (Primitive("cylinder", (radius, length / 2)),), cylinder_mesh(radius, length / 2),
        f"{name}-{_cm(2 * radius, length)}",
    )  # fmt: skip


def draw_shape(rng: np.random.Generator, kind: str) -> Shape:
    """A parametric solid of ``kind`` (one of :data:`SHAPE_KINDS`) with dimensions drawn from ``rng`` (metres; most
    fit between the jaws of a 2–8 cm gripper one way or another, some do not, and are labelled so)."""
    if kind == "box":
        width = rng.uniform(0.02, 0.07)
        return _box("box", np.array([rng.uniform(width, 0.16), width, rng.uniform(0.015, 0.08)]))
    if kind == "plate":
        return _box("plate", np.array([rng.uniform(0.05, 0.2), rng.uniform(0.04, 0.12), rng.uniform(0.004, 0.012)]))
    if kind == "cylinder":
        return _cylinder("cylinder", rng.uniform(0.01, 0.04), rng.uniform(0.03, 0.2))
    if kind == "stick":
        length, width = rng.uniform(0.12, 0.22), rng.uniform(0.01, 0.03)
        if rng.random() < 0.5:
            return _cylinder("stick", width / 2, length)
        return _box("stick", np.array([length, width, width * rng.uniform(0.5, 1.0)]))
    if kind == "capsule":
        radius, length = rng.uniform(0.01, 0.035), rng.uniform(0.03, 0.15)
        return Shape(
            "capsule", (Primitive("capsule", (radius, length / 2)),), capsule_mesh(radius, length / 2),
            f"capsule-{_cm(2 * radius, length + 2 * radius)}",
        )  # fmt: skip
    if kind == "ring":
        major, minor = rng.uniform(0.02, 0.06), rng.uniform(0.004, 0.015)
        angles = 2 * math.pi * np.arange(RING_SEGMENTS) / RING_SEGMENTS
        chord = 2 * major * math.sin(math.pi / RING_SEGMENTS)
        pieces = []
        for a in angles + math.pi / RING_SEGMENTS:  # capsule centres midway between the chain's joints
            centre = major * math.cos(math.pi / RING_SEGMENTS) * np.array([math.cos(a), math.sin(a), 0.0])
            tangent = np.array([-math.sin(a), math.cos(a), 0.0])
            pieces.append(Primitive("capsule", (minor, chord / 2), tuple(centre), _quat_z_to(tangent)))
        return Shape("ring", tuple(pieces), torus_mesh(major, minor), f"ring-{_cm(2 * (major + minor), 2 * minor)}")
    if kind == "l_shape":
        arm_a, arm_b = rng.uniform(0.05, 0.14), rng.uniform(0.04, 0.12)
        thick, height = rng.uniform(0.01, 0.035), rng.uniform(0.01, 0.04)
        # Arm A along x over [0, arm_a] × [0, thick]; arm B along y over [0, thick] × [thick, arm_b]; then centred.
        centre = np.array([arm_a / 2, arm_b / 2, 0.0])
        boxes = [
            (np.array([arm_a, thick, height]) / 2, np.array([arm_a / 2, thick / 2, 0.0]) - centre),
            (np.array([thick, arm_b - thick, height]) / 2, np.array([thick / 2, (thick + arm_b) / 2, 0.0]) - centre),
        ]
        pieces = tuple(Primitive("box", tuple(float(v) for v in h), tuple(float(v) for v in c)) for h, c in boxes)
        surface = TriMesh.concatenate([box_mesh(h, c) for h, c in boxes])
        return Shape("l_shape", pieces, surface, f"l_shape-{_cm(arm_a, arm_b, thick, height)}")
    raise ValueError(f"unknown shape kind {kind!r}; known: {', '.join(SHAPE_KINDS)}")
