"""Antipodal contact pairs on one closed mesh by friction-cone rejection (numpy only; STYLE.md item 16).

For each of ``samples`` points drawn uniformly by area on the surface (outward normal n₀), a closing direction d is
drawn uniformly inside the friction cone about −n₀ (half-angle α = atan μ). Two jaws closing along the line
``p + t·d`` from either side first touch the mesh at its first and last crossings (:func:`synth.raycast.line_extremes`
— the sampled point itself unless something stands in front of it): contacts c₁ (normal n₁) and c₂ (normal n₂),
width ``|c₂ − c₁|``, axis ``a = (c₂ − c₁)/width``. The pair is **antipodal** when the axis lies inside both
contacts' cones: ``angle(a, −n₁) ≤ α`` and ``angle(a, n₂) ≤ α`` (Nguyen 1988; dex-net's ``within_cone``).

Everything is a pure function of the mesh (any frame, metres) and the passed-in ``np.random.Generator``; whether a
gripper can reach the pair is :mod:`synth.collision`'s business.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from synth.meshes import TriMesh
from synth.raycast import line_extremes

#: Shortest pair kept, metres: below it both crossings are one point (a line grazing an edge).
MIN_WIDTH_M = 1e-4


@dataclass(frozen=True)
class ContactPairs:
    """(n, 3) contacts ``c1``, ``c2`` and their outward unit normals ``n1``, ``n2``; ``axis`` (n, 3) unit from c1 to
    c2; ``width`` (n,) metres; ``angle1``, ``angle2`` (n,) radians of the axis off each contact's inward normal;
    ``antipodal`` (n,) bool: both within the cone."""

    c1: NDArray[np.float64]
    c2: NDArray[np.float64]
    n1: NDArray[np.float64]
    n2: NDArray[np.float64]
    axis: NDArray[np.float64]
    width: NDArray[np.float64]
    angle1: NDArray[np.float64]
    angle2: NDArray[np.float64]
    antipodal: NDArray[np.bool_]

    def __len__(self) -> int:
        return len(self.width)

    @property
    def centre(self) -> NDArray[np.float64]:
        return 0.5 * (self.c1 + self.c2)

    def subset(self, keep: NDArray[np.bool_] | NDArray[np.int64]) -> ContactPairs:
        return ContactPairs(**{name: getattr(self, name)[keep] for name in self.__dataclass_fields__})


def orthonormal_basis(axis: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Two unit vectors (n, 3) each, perpendicular to the unit ``axis`` (n, 3) and to each other."""
    helper = np.where(np.abs(axis[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    first = np.cross(axis, helper)
    first /= np.linalg.norm(first, axis=1, keepdims=True)
    return first, np.cross(axis, first)


def sample_in_cone(rng: np.random.Generator, axis: NDArray[np.float64], half_angle_rad: float) -> NDArray[np.float64]:
    """One direction per unit ``axis`` (n, 3), uniform on the spherical cap within ``half_angle_rad`` of it."""
    count = len(axis)
    cos_theta = 1.0 - rng.random(count) * (1.0 - np.cos(half_angle_rad))
    sin_theta = np.sqrt(np.clip(1.0 - cos_theta**2, 0.0, None))
    phi = rng.uniform(0.0, 2 * np.pi, count)
    first, second = orthonormal_basis(axis)
    return (
        cos_theta[:, None] * axis
        + (sin_theta * np.cos(phi))[:, None] * first
        + (sin_theta * np.sin(phi))[:, None] * second
    )


def _angle(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.arccos(np.clip(np.einsum("nk,nk->n", u, v), -1.0, 1.0))


def sample_contact_pairs(
    mesh: TriMesh, rng: np.random.Generator, *, samples: int, cone_half_angle_rad: float
) -> ContactPairs:
    """Up to ``samples`` contact pairs on the closed ``mesh`` (see the module docstring); lines that touch it at one
    point only are dropped, so fewer may come back."""
    points, normals = mesh.sample_surface(rng, samples)
    directions = sample_in_cone(rng, -normals, cone_half_angle_rad)
    t_min, face_min, t_max, face_max = line_extremes(points, directions, mesh.triangles)
    keep = np.isfinite(t_min) & (t_max - t_min > MIN_WIDTH_M)
    d, t_min, t_max = directions[keep], t_min[keep], t_max[keep]
    origin = points[keep]
    c1 = origin + t_min[:, None] * d
    c2 = origin + t_max[:, None] * d
    n1, n2 = mesh.face_normals[face_min[keep]], mesh.face_normals[face_max[keep]]
    angle1, angle2 = _angle(d, -n1), _angle(d, n2)
    return ContactPairs(
        c1=c1,
        c2=c2,
        n1=n1,
        n2=n2,
        axis=d,
        width=t_max - t_min,
        angle1=angle1,
        angle2=angle2,
        antipodal=(angle1 <= cone_half_angle_rad) & (angle2 <= cone_half_angle_rad),
    )
