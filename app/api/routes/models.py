"""The model store over HTTP: list the versions, read one's metadata, and activate one (roll forward or back).

Reading is open (unless ``GRASP_API_KEY_ALL``); activation needs the operator's key whenever one is set. An
activation replaces the name's ``latest`` pointer atomically (``ModelStore.activate``), after the version passes
every check a load makes (sha256, library versions, trusted types), so a replica never finds a broken model
behind the pointer.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path
from starlette.concurrency import run_in_threadpool

from app.api.auth import ApiKeyIfAll, ApiKeyRequired
from app.api.deps import ServiceStateDep, SettingsDep
from app.api.memory import release_unused_heap
from app.api.schemas import ActivationResponse, ErrorResponse, ModelOut, ModelsResponse, ModelVersionOut
from app.errors import ActivationRefused, ModelIncompatibleError, ModelIntegrityError, ModelNotFoundError
from app.store import MODEL_NAME_PATTERN, ModelStore

router = APIRouter(prefix="/models", tags=["models"])

# Path parameters name folders of the store: the same characters a published name may have, so nothing in a URL
# can reach outside it.
NAME_PATTERN = f"^{MODEL_NAME_PATTERN}$"
VERSION_PATTERN = r"^v[0-9]{4,}$"
ModelName = Annotated[str, Path(pattern=NAME_PATTERN, max_length=100, examples=["grasp-forest"])]
ModelVersion = Annotated[str, Path(pattern=VERSION_PATTERN, max_length=20, examples=["v0003"])]

ERRORS: dict[int | str, dict[str, Any]] = {
    404: {"model": ErrorResponse, "description": "No such model or version"},
    401: {"model": ErrorResponse, "description": "X-API-Key required"},
    403: {"model": ErrorResponse, "description": "Wrong X-API-Key"},
}


def _active_or_none(store: ModelStore, name: str) -> str | None:
    try:
        return store.active_version(name)
    except ModelNotFoundError:
        return None


def _version_out(store: ModelStore, name: str, version: str, active: str | None) -> ModelVersionOut:
    try:
        metadata = store.metadata(name, version)
    except (ModelNotFoundError, ModelIntegrityError):
        metadata = {}
    return ModelVersionOut(
        version=version,
        active=version == active,
        created_at=metadata.get("created_at"),
        feature_set=metadata.get("feature_set"),
        artefact_bytes=metadata.get("artefact_bytes"),
        training_job=metadata.get("training_job"),
    )


@router.get("", response_model=ModelsResponse, summary="Every model and version", dependencies=[ApiKeyIfAll])
async def list_models(settings: SettingsDep, state: ServiceStateDep) -> ModelsResponse:
    """The store's model names with their versions (oldest first), the active one marked."""
    store = ModelStore(settings.model_store_dir)
    models = []
    for name in store.names():
        active = _active_or_none(store, name)
        versions = [_version_out(store, name, v, active) for v in store.versions(name)]
        models.append(ModelOut(name=name, active_version=active, versions=versions))
    serving = None if state.model is None else f"{state.model.name}/{state.model.version}"
    return ModelsResponse(models=models, serving=serving)


@router.get(
    "/{name}/{version}",
    summary="A version's metadata",
    responses={**ERRORS, 200: {"description": "The version's metadata.json, and whether it is active"}},
    dependencies=[ApiKeyIfAll],
)
async def model_metadata(name: ModelName, version: ModelVersion, settings: SettingsDep) -> dict[str, Any]:
    """Everything the training job recorded: datasets and digests, config, selected features, CV figures, the
    ranking study, library versions, size, sha256, when and by which job it was made."""
    store = ModelStore(settings.model_store_dir)
    if version not in store.versions(name):
        raise ModelNotFoundError(f"no version {version!r} of model {name!r}")
    return {**store.metadata(name, version), "active": _active_or_none(store, name) == version}


@router.post(
    "/{name}/{version}/activate",
    response_model=ActivationResponse,
    summary="Make a version the active one (roll forward or back)",
    responses={**ERRORS, 409: {"model": ErrorResponse, "description": "The version fails its checks"}},
    dependencies=[ApiKeyRequired],
)
async def activate(name: ModelName, version: ModelVersion, settings: SettingsDep) -> ActivationResponse:
    """Verify the version as a load would, then point ``latest`` at it; every replica following the pointer
    (:mod:`app.api.reload`) switches to it within its reload interval."""
    store = ModelStore(settings.model_store_dir)
    if version not in store.versions(name):
        raise ModelNotFoundError(f"no version {version!r} of model {name!r}")
    try:
        await run_in_threadpool(store.load, name, version)  # reading and checking a few MB: off the event loop
    except (ModelIntegrityError, ModelIncompatibleError) as error:
        raise ActivationRefused(f"{name} {version} was not activated: {error}") from error
    finally:
        await run_in_threadpool(release_unused_heap)  # the checked copy is garbage now: return its pages
    previous = _active_or_none(store, name)
    store.activate(name, version)
    return ActivationResponse(name=name, version=version, previous_version=previous)
