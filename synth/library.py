"""Where objects come from, and one object drawn: its solid scaled to what a gripper can hold, colour, mass and id.

Sources (each can be left out with ``--sources``):

* ``shapes`` — the parametric solids of :mod:`synth.shapes`, dimensions drawn per object;
* ``pybullet`` — the ~1000 procedurally generated meshes the ``pybullet`` wheel ships under
  ``pybullet_data/random_urdfs/NNN/NNN.obj`` (the mesh files only; bullet never runs). Each OBJ holds several
  ``convex_N`` parts, which become MuJoCo's collision pieces as they are; ``168/168.obj`` is all NaN and is skipped
  where it is drawn (:func:`synth.meshes.read_mesh_parts`, ``strict=False``);
* ``robosuite`` — the meshes robosuite's object models use (``models/assets/objects/*.xml`` that name one mesh
  file: bottle, bread, can, cereal, lemon, milk), read from the package's files (robosuite is never imported);
* ``user`` — every ``.obj`` / ``.stl`` under ``--objects DIR``, all read (strictly) when the library is made, so a
  bad folder is refused before any frame is rendered (:class:`LibraryError` names the folder and the file).

Scale. A mesh's units are whatever its file used (pybullet's URDFs scale theirs by 0.015), so every mesh is scaled
afresh per draw: its middle box side (of its axis-aligned box in its own frame) to a length drawn from
``middle_side_m`` — the side a top-down gripper most often closes across — and never its longest past
``longest_side_m``. Meshes collide in MuJoCo by each part's convex hull (a user's non-convex mesh rests on its
hull); labels are computed on the mesh itself.

Object ids (``objects.csv``, for object-wise folds) name the solid *and its size*: ``pybullet-042-s07`` (the longest
side in 20 % steps from 1 cm: step 7 ≈ 3.6 cm), ``shape-box-12x4x3cm`` (sides rounded to centimetres), so the same
mesh at about the same size is one object wherever it appears, and a different size is a different object.
"""

from __future__ import annotations

import colorsys
import hashlib
import importlib.util
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from synth.meshes import MESH_SUFFIXES, MeshError, TriMesh, read_mesh_parts
from synth.shapes import SHAPE_KINDS, Shape, draw_shape

SOURCES = ("shapes", "pybullet", "robosuite", "user")
#: How often each source is drawn when all are available (renormalised over those in use); a user's folder, when
#: given, takes half.
SOURCE_WEIGHTS = {"shapes": 0.35, "pybullet": 0.45, "robosuite": 0.2}
USER_SHARE = 0.5
SIZE_STEP = 1.2


class LibraryError(ValueError):
    """An object source that cannot be used (a bad ``--objects`` folder, a package that is not installed)."""


@dataclass(frozen=True)
class MeshEntry:
    """One mesh file of a source: ``name`` (unique within it), ``path``, and whether it is read strictly."""

    source: str
    name: str
    path: Path
    strict: bool


@dataclass(frozen=True, eq=False)
class ObjectInstance:
    """An object drawn for a scene: ``object_id`` (see the module docstring), ``shape`` in its own frame (metres),
    ``rgba`` (4,) 0–1, ``texture`` (``None``, a builtin name, or a PNG path), ``mass_kg``, ``friction``
    (sliding coefficient), ``scale`` (file units → metres; 1 for parametric shapes)."""

    object_id: str
    source: str
    shape: Shape
    rgba: tuple[float, float, float, float]
    texture: str | None
    texture_rgb: tuple[tuple[float, float, float], tuple[float, float, float]]
    mass_kg: float
    friction: float
    scale: float

    @property
    def volume_proxy_m3(self) -> float:
        """The product of its box's sides (what "largest object" in a frame compares)."""
        return float(np.prod(self.shape.surface.extents))


def _package_dir(name: str) -> Path | None:
    spec = importlib.util.find_spec(name)  # finds the package without importing it
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations)))


def pybullet_entries() -> list[MeshEntry]:
    root = _package_dir("pybullet_data")
    if root is None or not (root / "random_urdfs").is_dir():
        return []
    return [
        MeshEntry("pybullet", d.name, d / f"{d.name}.obj", strict=False)
        for d in sorted((root / "random_urdfs").iterdir())
        if (d / f"{d.name}.obj").is_file()
    ]


def robosuite_entries() -> list[MeshEntry]:
    root = _package_dir("robosuite")
    folder = root / "models" / "assets" / "objects" if root else None
    if folder is None or not folder.is_dir():
        return []
    entries = []
    for xml in sorted(folder.glob("*.xml")):
        meshes = ET.parse(xml).getroot().findall("./asset/mesh")
        if xml.stem.endswith("-visual") or len(meshes) != 1:
            continue  # visual twins repeat a mesh; models of several primitives have no mesh file
        path = (xml.parent / meshes[0].get("file", "")).resolve()
        if path.suffix.lower() in MESH_SUFFIXES and path.is_file():
            entries.append(MeshEntry("robosuite", xml.stem, path, strict=False))
    return entries


#: robosuite's textures that are one product's print (a cereal box, a soda can): objects may wear them, tables not.
PRODUCT_TEXTURES = frozenset({"bread", "can", "cereal", "glass", "lemon", "soda"})


def robosuite_textures() -> list[Path]:
    """robosuite's texture images (wood, plaster, metal, …), for tables and objects; empty without robosuite."""
    root = _package_dir("robosuite")
    folder = root / "models" / "assets" / "textures" if root else None
    return sorted(folder.glob("*.png")) if folder is not None and folder.is_dir() else []


def user_entries(folder: Path) -> list[MeshEntry]:
    """Every mesh under ``folder``, each read now (:class:`LibraryError` on a missing or empty folder, or a mesh
    that cannot be read or simulated)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise LibraryError(f"--objects folder not found (or not a folder): {folder}")
    files = sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)
    if not files:
        raise LibraryError(f"--objects folder {folder} holds no {' or '.join(MESH_SUFFIXES)} meshes")
    entries = []
    for path in files:
        try:
            load_parts(path, True)
        except MeshError as error:
            raise LibraryError(f"--objects folder {folder}: cannot use {path.relative_to(folder)}: {error}") from None
        entries.append(MeshEntry("user", path.relative_to(folder).with_suffix("").as_posix(), path, strict=True))
    return entries


@lru_cache(maxsize=512)
def load_parts(path: Path, strict: bool) -> tuple[TriMesh, ...]:
    """The usable parts of a mesh file, centred on their joint box (file units); cached per process."""
    parts = [part for _, part in read_mesh_parts(path, strict=strict)]
    low, high = TriMesh.concatenate(parts).bounds
    centre = (low + high) / 2
    return tuple(TriMesh(p.vertices - centre, p.faces) for p in parts)


def _random_colour(rng: np.random.Generator) -> tuple[float, float, float]:
    r, g, b = colorsys.hsv_to_rgb(rng.random(), rng.random(), rng.uniform(0.15, 1.0))
    return (r, g, b)


class ObjectLibrary:
    """The sources in use, and :meth:`draw`. ``sources``: names from :data:`SOURCES` (``user`` needs
    ``user_folder``; a packaged source that is not installed is refused)."""

    def __init__(
        self,
        sources: tuple[str, ...],
        user_folder: Path | None = None,
        *,
        middle_side_m: tuple[float, float] = (0.02, 0.085),
        longest_side_m: float = 0.25,
        mass_kg: tuple[float, float] = (0.03, 0.6),
        friction: tuple[float, float] = (0.5, 1.2),
        texture_probability: float = 0.35,
    ) -> None:
        unknown = set(sources) - set(SOURCES)
        if unknown or not sources:
            raise LibraryError(f"unknown or no object sources {sorted(unknown)}; known: {', '.join(SOURCES)}")
        if ("user" in sources) != (user_folder is not None):
            raise LibraryError("the 'user' source and --objects DIR go together")
        self.sources = tuple(s for s in SOURCES if s in sources)
        self.entries: dict[str, list[MeshEntry]] = {}
        if user_folder is not None:  # first: a bad folder is the user's to fix, whatever else is missing
            self.entries["user"] = user_entries(user_folder)
        finders = {"pybullet": pybullet_entries, "robosuite": robosuite_entries}
        for source in self.sources:
            if source in finders:
                found = finders[source]()
                if not found:
                    package = "pybullet_data (pip install pybullet)" if source == "pybullet" else "robosuite"
                    raise LibraryError(f"object source {source!r} needs the {package} package files; not found")
                self.entries[source] = found
        weights = {s: SOURCE_WEIGHTS.get(s, 0.0) for s in self.sources if s != "user"}
        total = sum(weights.values())
        if "user" in self.sources:
            weights = {s: (1 - USER_SHARE) * w / total for s, w in weights.items()} if total else {}
            weights["user"] = 1.0 if not total else USER_SHARE
        else:
            weights = {s: w / total for s, w in weights.items()}
        self.weights = weights
        self.middle_side_m, self.longest_side_m = middle_side_m, longest_side_m
        self.mass_kg, self.friction, self.texture_probability = mass_kg, friction, texture_probability
        self.textures = robosuite_textures()

    @property
    def table_textures(self) -> list[str]:
        """The texture images a table may wear (robosuite's wood, plaster, tiles, …)."""
        return [str(p) for p in self.textures if p.stem not in PRODUCT_TEXTURES]

    def counts(self) -> dict[str, int]:
        """How many solids each source offers (shapes: its kinds)."""
        return {s: len(SHAPE_KINDS) if s == "shapes" else len(self.entries[s]) for s in self.sources}

    def fingerprint(self) -> str:
        """A digest of every entry's source, name and file size: equal on two machines that draw the same objects."""
        digest = hashlib.sha256()
        for source in self.sources:
            for entry in self.entries.get(source, []):
                digest.update(f"{source}/{entry.name}/{entry.path.stat().st_size}\n".encode())
        digest.update(",".join(self.sources).encode())
        return digest.hexdigest()[:16]

    def _mesh_shape(self, rng: np.random.Generator, entry: MeshEntry) -> tuple[Shape, float]:
        parts = load_parts(entry.path, entry.strict)
        surface = TriMesh.concatenate(list(parts))
        sides = np.sort(surface.extents)
        scale = rng.uniform(*self.middle_side_m) / sides[1]
        scale = min(scale, self.longest_side_m / sides[2])
        longest = sides[2] * scale
        step = round(math.log(longest / 0.01) / math.log(SIZE_STEP))
        shape = Shape(
            entry.name,
            tuple(p.scaled(scale) for p in parts),
            surface.scaled(scale),
            f"{entry.source}-{entry.name.replace('/', '_')}-s{step:02d}",
        )
        return shape, scale

    def draw(self, rng: np.random.Generator) -> ObjectInstance:
        """One object from ``rng``: a source by weight, a solid within it uniformly, then scale, looks and mass."""
        names = list(self.weights)
        source = names[int(rng.choice(len(names), p=[self.weights[n] for n in names]))]
        scale = 1.0
        if source == "shapes":
            shape = draw_shape(rng, SHAPE_KINDS[int(rng.integers(len(SHAPE_KINDS)))])
            object_id = f"shape-{shape.size_key}"
        else:
            entries = self.entries[source]
            for _ in range(10):  # a packaged mesh that cannot be simulated (pybullet's 168) is drawn again
                entry = entries[int(rng.integers(len(entries)))]
                try:
                    shape, scale = self._mesh_shape(rng, entry)
                    break
                except MeshError:
                    continue
            else:
                raise LibraryError(f"source {source!r}: ten meshes in a row could not be simulated")
            object_id = shape.size_key
        texture = None
        if rng.random() < self.texture_probability:
            choices = ["checker", "gradient", *(str(p) for p in self.textures)]
            texture = choices[int(rng.integers(len(choices)))]
        return ObjectInstance(
            object_id=object_id,
            source=source,
            shape=shape,
            rgba=(*_random_colour(rng), 1.0),
            texture=texture,
            texture_rgb=(_random_colour(rng), _random_colour(rng)),
            mass_kg=float(math.exp(rng.uniform(math.log(self.mass_kg[0]), math.log(self.mass_kg[1])))),
            friction=float(rng.uniform(*self.friction)),
            scale=float(scale),
        )
