"""The model store: versioned, atomically published, verified on load.

Layout::

    <root>/<name>/<version>/model.skops     the GraspModel, skops format (zip-compressed)
    <root>/<name>/<version>/metadata.json   what made it (see :func:`environment`), its sha256, metrics, …
    <root>/<name>/latest                    one line: the active version

**Publishing** writes a version into ``<root>/<name>/.tmp-…``, fsyncs the files and the folder, then renames it to
its version folder (a rename is atomic on POSIX; it refuses to replace an existing non-empty folder, so two publishers
never overwrite each other), and finally replaces ``latest`` by writing ``.latest.tmp-…`` and ``os.replace``-ing it.
A crash at any point leaves either the previous state or the new one: a half-written version stays under a
``.tmp-`` name that listing and loading ignore (:meth:`ModelStore.remove_stale` deletes them).

**Loading** checks, in order: the version exists; the artefact's sha256 equals the one in its metadata (a tampered
or truncated file is refused); the recorded environment is compatible — same Python and numpy major versions,
scikit-learn and OpenCV minor versions (LightGBM's major one where recorded), a known feature set — since tree
internals and filter rounding may change between them (``pyproject.toml`` pins those two to the minor version the
shipped model was made with); and skops finds no types beyond :data:`TRUSTED_TYPES` in the file (skops builds
objects only from types it is told to trust, unlike pickle or joblib, which run arbitrary code).
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import re
import shutil
import uuid
import zipfile
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import cv2
import lightgbm
import numpy as np
import sklearn
import skops
import skops.io as sio

from app.core.features.fpfh import fpfh_available
from app.core.features.registry import FEATURE_SETS
from app.core.grasp_model import GraspModel
from app.errors import ModelIncompatibleError, ModelIntegrityError, ModelNotFoundError, ModelStoreError

ARTEFACT = "model.skops"
METADATA = "metadata.json"
LATEST = "latest"
_VERSION_RE = re.compile(r"^v(\d{4,})$")
#: The only non-builtin types a model file may contain.
TRUSTED_TYPES: tuple[str, ...] = (
    "app.core.boosting.BoostedTrees",
    "app.core.calibration.ProbabilityCalibration",
    "app.core.execution_ranking.ExecutionRanker",
    "app.core.forest.WeightedRandomForestClassifier",
    "app.core.foreground.ForegroundConfig",
    "app.core.geometric_ranking.GeometricRanker",
    "app.core.grasp_model.GraspModel",
    "app.core.linear_scorer.StripLinearScorer",
    "app.core.scale.ScaleConfig",
    "sklearn.tree._classes.DecisionTreeClassifier",
    "sklearn.tree._tree.Tree",
)


def environment() -> dict[str, str]:
    """Versions of what a model depends on, recorded with it and checked on load."""
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scikit-learn": sklearn.__version__,
        "opencv": cv2.__version__,
        "skops": skops.__version__,
        "lightgbm": lightgbm.__version__,
    }


def _minor(version: str) -> str:
    return ".".join(version.split(".")[:2])


def _major(version: str) -> str:
    return version.split(".")[0]


def check_compatible(recorded: dict[str, str], feature_set_name: str) -> None:
    """Raise :class:`ModelIncompatibleError` unless a model made in ``recorded`` can run here."""
    here = environment()
    rules = {"python": _major, "numpy": _major, "scikit-learn": _minor, "opencv": _minor}
    if "lightgbm" in recorded:  # recorded since the boosted trees; their model text is read by the same major
        rules["lightgbm"] = _major
    problems = [
        f"{lib} {recorded.get(lib, '?')} (here {here[lib]})"
        for lib, level in rules.items()
        if level(recorded.get(lib, "?")) != level(here[lib])
    ]
    if feature_set_name not in FEATURE_SETS:
        problems.append(f"feature set {feature_set_name!r} (known here: {', '.join(FEATURE_SETS)})")
    if problems:
        raise ModelIncompatibleError("model was made with " + "; ".join(problems) + " — retrain it with this build")
    if FEATURE_SETS[feature_set_name].cloud_descriptor == "fpfh" and not fpfh_available():
        raise ModelIncompatibleError(
            f"feature set {feature_set_name!r} needs open3d, which is not installed: pip install '.[fpfh]'"
        )


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_synced(path: Path, data: bytes) -> None:
    with open(path, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())


#: What a model name may be: it names a folder of the store, so nothing in it can reach outside.
MODEL_NAME_PATTERN = r"[A-Za-z0-9][A-Za-z0-9_.-]*"


@dataclass(frozen=True)
class StoredModel:
    """A loaded version: the model and its metadata."""

    name: str
    version: str
    model: GraspModel
    metadata: dict[str, Any]


class ModelStore:
    """Versioned models under ``root`` (see the module docstring)."""

    def __init__(self, root: Path | str) -> None:
        self.root = Path(root)

    # -- reading ------------------------------------------------------------------------------------------
    def names(self) -> list[str]:
        """Model names with at least one version."""
        if not self.root.is_dir():
            return []
        return sorted(p.name for p in self.root.iterdir() if p.is_dir() and self.versions(p.name))

    def versions(self, name: str) -> list[str]:
        """Published versions of ``name``, oldest first (half-written ``.tmp-`` folders are not versions)."""
        folder = self.root / name
        if not folder.is_dir():
            return []
        found = [p.name for p in folder.iterdir() if p.is_dir() and _VERSION_RE.match(p.name)]
        return sorted(found, key=lambda v: int(v[1:]))

    def active_version(self, name: str) -> str:
        """The version ``latest`` names; :class:`ModelNotFoundError` when there is none."""
        pointer = self.root / name / LATEST
        try:
            version = pointer.read_text().strip()
        except FileNotFoundError:
            raise ModelNotFoundError(f"no active version of model {name!r} under {self.root}") from None
        if version not in self.versions(name):
            raise ModelNotFoundError(f"{pointer} names {version!r}, which is not a published version")
        return version

    def metadata(self, name: str, version: str = "latest") -> dict[str, Any]:
        """A version's metadata, without loading the model."""
        version = self.active_version(name) if version == "latest" else version
        path = self.root / name / version / METADATA
        try:
            return json.loads(path.read_text())
        except FileNotFoundError:
            raise ModelNotFoundError(f"no version {version!r} of model {name!r} under {self.root}") from None
        except json.JSONDecodeError as error:
            raise ModelIntegrityError(f"{path} is not valid JSON: {error}") from None

    def load(self, name: str, version: str = "latest") -> StoredModel:
        """Load and verify a version (``"latest"`` = the active one)."""
        version = self.active_version(name) if version == "latest" else version
        metadata = self.metadata(name, version)
        path = self.root / name / version / ARTEFACT
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise ModelIntegrityError(f"{path} is missing") from None
        if _sha256(data) != metadata.get("sha256"):
            raise ModelIntegrityError(f"{path} does not match the sha256 in its metadata (altered or truncated)")
        check_compatible(metadata.get("environment", {}), metadata.get("feature_set", "?"))
        try:
            untrusted = sio.get_untrusted_types(data=data)
            unexpected = sorted(set(untrusted) - set(TRUSTED_TYPES))
            if unexpected:
                raise ModelIntegrityError(f"{path} holds types this service does not trust: {unexpected}")
            model = sio.loads(data, trusted=untrusted)
        except ModelIntegrityError:
            raise
        except Exception as error:  # skops raises many kinds on a corrupt file; all mean the same here
            raise ModelIntegrityError(f"{path} cannot be read as a model: {error}") from error
        if not isinstance(model, GraspModel):
            raise ModelIntegrityError(f"{path} holds a {type(model).__name__}, not a GraspModel")
        if model.forest is None:
            raise ModelIntegrityError(f"{path} holds a search-only model (no forest), which cannot rank grasps")
        return StoredModel(name=name, version=version, model=model, metadata=metadata)

    # -- writing ------------------------------------------------------------------------------------------
    def publish(self, name: str, model: GraspModel, metadata: dict[str, Any], *, activate: bool = True) -> StoredModel:
        """Write a new version atomically and (by default) make it the active one."""
        if not re.fullmatch(MODEL_NAME_PATTERN, name):
            raise ModelStoreError(f"model name {name!r} must be letters, digits, '.', '_' or '-'")
        if model.forest is None:
            raise ModelStoreError("a search-only model (no forest) cannot rank grasps and is not published")
        folder = self.root / name
        folder.mkdir(parents=True, exist_ok=True)
        # Deflate level 6, not 9: level 9 took an order of magnitude longer for a file a few per cent smaller.
        data = sio.dumps(model, compression=zipfile.ZIP_DEFLATED, compresslevel=6)
        staging = folder / f".tmp-{uuid.uuid4().hex}"
        staging.mkdir()
        try:
            for attempt in range(100):
                version = self._next_version(name, attempt)
                record = {
                    **metadata,
                    "name": name,
                    "version": version,
                    "created_at": datetime.now(UTC).isoformat(timespec="seconds"),
                    "feature_set": model.feature_set_name,
                    "environment": environment(),
                    "artefact": ARTEFACT,
                    "artefact_bytes": len(data),
                    "sha256": _sha256(data),
                }
                _write_synced(staging / ARTEFACT, data)
                _write_synced(staging / METADATA, (json.dumps(record, indent=2, sort_keys=True) + "\n").encode())
                _fsync_dir(staging)
                self._before_rename(staging)
                try:
                    os.rename(staging, folder / version)
                except OSError:  # another publisher took this number: try the next
                    continue
                _fsync_dir(folder)
                break
            else:
                raise ModelStoreError(f"could not claim a version folder under {folder}")
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
        if activate:
            self.activate(name, version)
        return StoredModel(name=name, version=version, model=model, metadata=record)

    def _before_rename(self, staging: Path) -> None:
        """Hook between writing a version and renaming it into place (tests simulate a crash here)."""

    def _next_version(self, name: str, attempt: int) -> str:
        existing = [int(v[1:]) for v in self.versions(name)]
        return f"v{(max(existing, default=0) + 1 + attempt):04d}"

    def activate(self, name: str, version: str) -> None:
        """Make ``version`` the one ``latest`` loads (atomic replace of the pointer file)."""
        if version not in self.versions(name):
            raise ModelNotFoundError(f"no version {version!r} of model {name!r} under {self.root}")
        folder = self.root / name
        temporary = folder / f".latest.tmp-{uuid.uuid4().hex}"
        _write_synced(temporary, f"{version}\n".encode())
        os.replace(temporary, folder / LATEST)
        _fsync_dir(folder)

    def remove_stale(self, name: str) -> list[str]:
        """Delete half-written folders and pointer files left by crashed publishers; returns what went."""
        folder = self.root / name
        if not folder.is_dir():
            return []
        stale = [p for p in folder.iterdir() if p.name.startswith((".tmp-", ".latest.tmp-"))]
        for path in stale:
            shutil.rmtree(path) if path.is_dir() else path.unlink()
        return sorted(p.name for p in stale)
