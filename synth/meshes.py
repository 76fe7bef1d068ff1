"""Triangle meshes in metres, the OBJ and STL readers, and area-weighted surface sampling (numpy only).

A :class:`TriMesh` is ``vertices`` (n, 3) float64 and ``faces`` (m, 3) int64, counter-clockwise seen from outside
(so ``face_normals`` point outwards), in whatever frame its caller names: an object's own frame while it is drawn,
world (z up, metres) once the scene has settled.

Readers return the file's *parts*: an OBJ's ``o``/``g`` groups (the ``pybullet_data`` random objects hold one
convex piece per group, ``convex_0`` …), an STL's one mesh. A part with a non-finite vertex, fewer than four
faces or no extent along some axis cannot be simulated: ``strict=True`` (a user's folder) refuses the file,
``strict=False`` (a packaged library, where ``168/168.obj`` is all NaN) drops the part and refuses the file only
when nothing is left. Units are whatever the file used; the object library rescales every mesh anyway.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

#: Smallest extent along every axis of a usable part, in the file's units (a flat part has no volume).
MIN_PART_EXTENT = 1e-9
MESH_SUFFIXES = (".obj", ".stl")


class MeshError(ValueError):
    """A mesh file that cannot be read or simulated; the message names the file."""


@dataclass(frozen=True, eq=False)
class TriMesh:
    """A triangle mesh: ``vertices`` (n, 3) float64, ``faces`` (m, 3) int64 indices, outward winding."""

    vertices: NDArray[np.float64]
    faces: NDArray[np.int64]

    def __post_init__(self) -> None:
        vertices = np.ascontiguousarray(self.vertices, dtype=np.float64)
        faces = np.ascontiguousarray(self.faces, dtype=np.int64)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise ValueError(f"vertices must be (n, 3), got {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError(f"faces must be (m, 3), got {faces.shape}")
        if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
            raise ValueError(f"face indices must lie in [0, {len(vertices)}), got [{faces.min()}, {faces.max()}]")
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "faces", faces)

    @cached_property
    def triangles(self) -> NDArray[np.float64]:
        """Corner coordinates (m, 3, 3)."""
        return self.vertices[self.faces]

    @cached_property
    def _cross(self) -> NDArray[np.float64]:
        tri = self.triangles
        return np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])

    @cached_property
    def face_areas(self) -> NDArray[np.float64]:
        """Area of each face (m,), squared units."""
        return 0.5 * np.linalg.norm(self._cross, axis=1)

    @cached_property
    def face_normals(self) -> NDArray[np.float64]:
        """Unit outward normal of each face (m, 3); zero for a degenerate face."""
        norm = np.linalg.norm(self._cross, axis=1, keepdims=True)
        return np.divide(self._cross, norm, out=np.zeros_like(self._cross), where=norm > 0)

    @cached_property
    def volume_centroid(self) -> NDArray[np.float64]:
        """Centre of mass (3,) of the solid the closed, outward-wound mesh bounds, at uniform density: the signed
        tetrahedra from the origin to each face, weighted by volume (the divergence theorem). A mesh of several closed
        parts counts a region where parts overlap twice. Falls back to the vertices' mean for a mesh without volume."""
        tri = self.triangles
        volumes = np.einsum("fk,fk->f", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
        total = volumes.sum()
        if abs(total) <= 1e-12 * float(np.abs(volumes).sum()):
            return self.vertices.mean(axis=0)
        return (volumes[:, None] * tri.sum(axis=1)).sum(axis=0) / (4.0 * total)

    @property
    def area(self) -> float:
        return float(self.face_areas.sum())

    @property
    def bounds(self) -> NDArray[np.float64]:
        """(2, 3): lowest and highest corner of the axis-aligned box."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    @property
    def extents(self) -> NDArray[np.float64]:
        """Side lengths (3,) of the axis-aligned box."""
        low, high = self.bounds
        return high - low

    def transformed(self, rotation: NDArray[np.float64], translation: NDArray[np.float64]) -> TriMesh:
        """The mesh with every vertex mapped to ``rotation @ v + translation`` (a rotation keeps the winding)."""
        return TriMesh(self.vertices @ np.asarray(rotation).T + np.asarray(translation), self.faces)

    def scaled(self, factor: float) -> TriMesh:
        return TriMesh(self.vertices * factor, self.faces)

    def sample_surface(self, rng: np.random.Generator, count: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``count`` points drawn uniformly by area, with their faces' outward normals: (count, 3) each."""
        areas = self.face_areas
        if areas.sum() <= 0:
            raise ValueError("cannot sample a mesh without area")
        face = rng.choice(len(areas), size=count, p=areas / areas.sum())
        u, v = rng.random(count), rng.random(count)
        flip = u + v > 1.0  # fold the unit square onto the triangle
        u, v = np.where(flip, 1.0 - u, u), np.where(flip, 1.0 - v, v)
        tri = self.triangles[face]
        points = tri[:, 0] + u[:, None] * (tri[:, 1] - tri[:, 0]) + v[:, None] * (tri[:, 2] - tri[:, 0])
        return points, self.face_normals[face]

    @staticmethod
    def concatenate(meshes: list[TriMesh]) -> TriMesh:
        """One mesh holding all of ``meshes`` (their faces re-indexed)."""
        offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
        return TriMesh(
            np.concatenate([m.vertices for m in meshes]),
            np.concatenate([m.faces + off for m, off in zip(meshes, offsets, strict=True)]),
        )


def usable(mesh: TriMesh) -> str | None:
    """Why ``mesh`` cannot be simulated (``None`` when it can)."""
    if not np.isfinite(mesh.vertices).all():
        return "non-finite vertices"
    if len(mesh.faces) < 4:
        return f"{len(mesh.faces)} faces (a solid needs at least 4)"
    if (mesh.extents <= MIN_PART_EXTENT).any():
        return "no extent along some axis"
    return None


def _compact(vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> TriMesh:
    used, inverse = np.unique(faces, return_inverse=True)
    return TriMesh(vertices[used], inverse.reshape(-1, 3))


def _parse_obj(path: Path) -> list[tuple[str, TriMesh]]:
    vertices: list[list[float]] = []
    groups: list[tuple[str, list[list[int]]]] = [("default", [])]
    for number, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), start=1):
        tokens = line.split()
        if not tokens:
            continue
        try:
            if tokens[0] == "v":
                vertices.append([float(t) for t in tokens[1:4]])
                if len(vertices[-1]) != 3:
                    raise ValueError("a vertex needs 3 coordinates")
            elif tokens[0] in ("o", "g"):
                groups.append((" ".join(tokens[1:]) or f"group{len(groups)}", []))
            elif tokens[0] == "f":
                corners = [int(t.split("/")[0]) for t in tokens[1:]]
                if len(corners) < 3:
                    raise ValueError("a face needs 3 corners")
                index = [c - 1 if c > 0 else len(vertices) + c for c in corners]
                groups[-1][1].extend([index[0], index[k], index[k + 1]] for k in range(1, len(index) - 1))
        except ValueError as error:
            raise MeshError(f"{path}:{number}: {error}: {line.strip()[:60]!r}") from None
    if not vertices:
        raise MeshError(f"{path}: no vertices")
    points = np.asarray(vertices, dtype=np.float64)
    parts = []
    for name, faces in groups:
        if not faces:
            continue
        index = np.asarray(faces, dtype=np.int64)
        if index.min() < 0 or index.max() >= len(points):
            raise MeshError(f"{path}: group {name!r} refers to vertices that do not exist")
        parts.append((name, _compact(points, index)))
    if not parts:
        raise MeshError(f"{path}: no faces")
    return parts


def _parse_stl(path: Path) -> list[tuple[str, TriMesh]]:
    data = path.read_bytes()
    if len(data) >= 84 and len(data) == 84 + 50 * struct.unpack_from("<I", data, 80)[0]:
        records = np.frombuffer(data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]), offset=84)
        corners = records["v"].astype(np.float64).reshape(-1, 3)
    else:
        text = data.decode("ascii", errors="replace")
        if not text.lstrip().startswith("solid"):
            raise MeshError(f"{path}: neither a binary STL (size does not match its count) nor an ASCII one")
        try:
            rows = [line.split()[1:4] for line in text.splitlines() if line.strip().startswith("vertex")]
            corners = np.asarray([[float(t) for t in row] for row in rows], dtype=np.float64).reshape(-1, 3)
        except ValueError as error:
            raise MeshError(f"{path}: bad vertex line: {error}") from None
        if len(corners) % 3:
            raise MeshError(f"{path}: {len(corners)} vertex lines is not a multiple of 3")
    if not len(corners):
        raise MeshError(f"{path}: no facets")
    # STL repeats each corner per facet: weld identical ones (exact float equality, as the file wrote them).
    welded, inverse = np.unique(corners, axis=0, return_inverse=True)
    return [(path.stem, TriMesh(welded, inverse.reshape(-1, 3)))]


def read_mesh_parts(path: Path, *, strict: bool) -> list[tuple[str, TriMesh]]:
    """The parts of an ``.obj`` or ``.stl`` file (see the module docstring for ``strict``); :class:`MeshError`
    names the file and what is wrong."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise MeshError(f"{path}: not a mesh file (expected {', '.join(MESH_SUFFIXES)})")
    try:
        parts = _parse_obj(path) if suffix == ".obj" else _parse_stl(path)
    except OSError as error:
        raise MeshError(f"{path}: cannot be read: {error}") from None
    kept = []
    for name, part in parts:
        problem = usable(part)
        if problem is None:
            kept.append((name, part))
        elif strict:
            raise MeshError(f"{path}: part {name!r} cannot be simulated: {problem}")
    if not kept:
        raise MeshError(f"{path}: no part can be simulated ({', '.join(usable(p) or '' for _, p in parts)})")
    return kept
