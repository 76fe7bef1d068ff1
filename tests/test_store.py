from __future__ import annotations

import json
import multiprocessing
import os
from pathlib import Path

import numpy as np
import pytest
import skops.io as sio

from app import store as store_module
from app.core.forest_walk import PackedForest
from app.errors import ModelIncompatibleError, ModelIntegrityError, ModelNotFoundError, ModelStoreError
from app.store import ARTEFACT, LATEST, METADATA, ModelStore, check_compatible, environment
from tests.factories import make_grasp_model

FEATURES = np.random.default_rng(0).random((5, 2110)).astype(np.float32)


def _publish(store: ModelStore, seed: int, **kwargs):
    return store.publish("grasp-forest", make_grasp_model(seed), {"note": f"seed {seed}"}, **kwargs)


def test_publish_and_load_round_trip(tmp_path: Path) -> None:
    store = ModelStore(tmp_path)
    published = _publish(store, 1)
    assert published.version == "v0001"
    loaded = store.load("grasp-forest")
    assert loaded.version == "v0001"
    np.testing.assert_array_equal(loaded.model.probability(FEATURES), published.model.probability(FEATURES))
    # The forest's packed trees (derived data, not in the artefact) are rebuilt on loading, not on every predict.
    assert isinstance(loaded.model.forest._packed, PackedForest)
    meta = loaded.metadata
    assert meta["note"] == "seed 1" and meta["feature_set"] == "thesis-v1"
    assert meta["environment"] == environment()
    assert (
        len(meta["sha256"]) == 64
        and meta["artefact_bytes"] == (tmp_path / "grasp-forest/v0001" / ARTEFACT).stat().st_size
    )
    assert store.names() == ["grasp-forest"]


def test_versions_increase_and_activate_switches(tmp_path: Path) -> None:
    store = ModelStore(tmp_path)
    first, second = _publish(store, 1), _publish(store, 2)
    assert (first.version, second.version) == ("v0001", "v0002")
    assert store.versions("grasp-forest") == ["v0001", "v0002"]
    assert store.active_version("grasp-forest") == "v0002"
    store.activate("grasp-forest", "v0001")
    assert store.load("grasp-forest").version == "v0001"
    inactive = _publish(store, 3, activate=False)
    assert store.active_version("grasp-forest") == "v0001"
    assert store.load("grasp-forest", inactive.version).version == "v0003"


@pytest.mark.parametrize(
    ("call", "error"),
    [
        (lambda s: s.load("nothing"), ModelNotFoundError),
        (lambda s: s.load("grasp-forest", "v0042"), ModelNotFoundError),
        (lambda s: s.activate("grasp-forest", "v0042"), ModelNotFoundError),
        (lambda s: s.publish("../escape", make_grasp_model(0), {}), ModelStoreError),
    ],
)
def test_missing_models_and_bad_names(tmp_path: Path, call, error: type[Exception]) -> None:
    store = ModelStore(tmp_path)
    _publish(store, 1)
    with pytest.raises(error):
        call(store)


def _tamper_flip_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def _tamper_truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:-100])


@pytest.mark.parametrize("tamper", [_tamper_flip_byte, _tamper_truncate, Path.unlink])
def test_tampered_or_truncated_artefacts_are_refused(tmp_path: Path, tamper) -> None:
    store = ModelStore(tmp_path)
    _publish(store, 1)
    tamper(tmp_path / "grasp-forest" / "v0001" / ARTEFACT)
    with pytest.raises(ModelIntegrityError):
        store.load("grasp-forest")


def _rewrite_metadata(tmp_path: Path, **changes) -> None:
    path = tmp_path / "grasp-forest" / "v0001" / METADATA
    meta = json.loads(path.read_text())
    for key, value in changes.items():
        if key == "environment":
            meta["environment"].update(value)
        else:
            meta[key] = value
    path.write_text(json.dumps(meta))


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"environment": {"scikit-learn": "0.24.2"}}, "scikit-learn 0.24.2"),
        ({"environment": {"numpy": "1.26.4"}}, "numpy 1.26.4"),
        ({"environment": {"opencv": "3.4.0"}}, "opencv 3.4.0"),
        ({"feature_set": "thesis-v9"}, "feature set 'thesis-v9'"),
    ],
)
def test_incompatible_environments_are_refused(tmp_path: Path, changes: dict, message: str) -> None:
    store = ModelStore(tmp_path)
    _publish(store, 1)
    _rewrite_metadata(tmp_path, **changes)
    with pytest.raises(ModelIncompatibleError, match=message):
        store.load("grasp-forest")


@pytest.mark.parametrize(("installed", "refused"), [(True, False), (False, True)])
def test_an_fpfh_model_needs_open3d(monkeypatch: pytest.MonkeyPatch, installed: bool, refused: bool) -> None:
    monkeypatch.setattr(store_module, "fpfh_available", lambda: installed)
    check = lambda: check_compatible(environment(), "thesis-fpfh-v1")  # noqa: E731
    if refused:
        with pytest.raises(ModelIncompatibleError, match=r"pip install '\.\[fpfh\]'"):
            check()
    else:
        check()
    check_compatible(environment(), "thesis-v1")  # the default feature set never needs it


class Payload:
    """A type no model file may contain."""

    def __init__(self) -> None:
        self.value = 1


def test_untrusted_types_are_refused_even_with_a_matching_digest(tmp_path: Path) -> None:
    import hashlib

    store = ModelStore(tmp_path)
    _publish(store, 1)
    data = sio.dumps({"model": Payload()})
    (tmp_path / "grasp-forest" / "v0001" / ARTEFACT).write_bytes(data)
    _rewrite_metadata(tmp_path, sha256=hashlib.sha256(data).hexdigest())
    with pytest.raises(ModelIntegrityError, match="does not trust"):
        store.load("grasp-forest")


def test_a_search_only_model_is_neither_published_nor_loaded(tmp_path: Path) -> None:
    """A model without a forest (training's intermediate rounds) cannot rank: the store refuses it both ways."""
    import dataclasses
    import hashlib

    store = ModelStore(tmp_path)
    _publish(store, 1)
    search_only = dataclasses.replace(make_grasp_model(2), forest=None, selected_columns=np.zeros(0, dtype=np.intp))
    with pytest.raises(ModelStoreError, match="search-only"):
        store.publish("grasp-forest", search_only, {})
    data = sio.dumps(search_only)
    (tmp_path / "grasp-forest" / "v0001" / ARTEFACT).write_bytes(data)
    _rewrite_metadata(tmp_path, sha256=hashlib.sha256(data).hexdigest())
    with pytest.raises(ModelIntegrityError, match="search-only"):
        store.load("grasp-forest")


class _CrashBeforeRename(ModelStore):
    def _before_rename(self, staging: Path) -> None:
        os._exit(17)  # the process dies between writing the version and renaming it into place


def _crashing_publish(root: str) -> None:
    _CrashBeforeRename(root).publish("grasp-forest", make_grasp_model(9), {"note": "never lands"})


def test_a_crash_between_writing_and_renaming_leaves_the_previous_model(tmp_path: Path) -> None:
    store = ModelStore(tmp_path)
    _publish(store, 1)
    process = multiprocessing.get_context("fork").Process(target=_crashing_publish, args=(str(tmp_path),))
    process.start()
    process.join(timeout=60)
    assert process.exitcode == 17
    leftovers = [p.name for p in (tmp_path / "grasp-forest").iterdir() if p.name.startswith(".tmp-")]
    assert len(leftovers) == 1  # the half-published version is there, under its temporary name
    assert store.versions("grasp-forest") == ["v0001"]
    loaded = store.load("grasp-forest")
    assert loaded.version == "v0001" and loaded.metadata["note"] == "seed 1"
    assert store.remove_stale("grasp-forest") == leftovers
    assert _publish(store, 2).version == "v0002"


def test_a_crash_while_switching_latest_keeps_the_old_pointer(tmp_path: Path) -> None:
    store = ModelStore(tmp_path)
    _publish(store, 1)
    _publish(store, 2, activate=False)  # the state after a crash between renaming and activating
    (tmp_path / "grasp-forest" / ".latest.tmp-dead").write_text("v0002\n")  # a crash mid-activate
    assert store.load("grasp-forest").version == "v0001"
    assert (tmp_path / "grasp-forest" / LATEST).read_text() == "v0001\n"


def test_a_latest_pointer_to_nothing_is_reported(tmp_path: Path) -> None:
    store = ModelStore(tmp_path)
    _publish(store, 1)
    (tmp_path / "grasp-forest" / LATEST).write_text("v0007\n")
    with pytest.raises(ModelNotFoundError, match="v0007"):
        store.load("grasp-forest")
