"""Loading the served model, and following the store's ``latest`` pointer without a restart.

Every replica sharing a model store polls the pointer of the name it serves every ``GRASP_RELOAD_INTERVAL_S``
(a read of one small file and a folder listing, never a reload per request). When the pointer names another
version, the replica loads and warms that version's detector on a worker thread, beside the one serving, and then
swaps the application's :class:`ServiceState` in one assignment: a request takes the state when it starts (the
``ServiceStateDep`` dependency) and finishes on that model, so none fails or mixes two models during the swap. A
version that does not load (altered, incompatible) is logged and skipped, and the replica keeps serving what it
has, until the pointer moves again. A pinned ``GRASP_MODEL_VERSION`` is never followed.
"""

from __future__ import annotations

import asyncio
import logging

from fastapi import FastAPI

from app.api.memory import release_unused_heap
from app.api.state import ServiceState
from app.config import Settings
from app.core.answer_ranking import AnswerRanker
from app.core.detector import DetectorConfig, GraspDetector
from app.core.grasp_checks import CheckConfig
from app.errors import ModelStoreError, NoObjectFound
from app.store import ModelStore

logger = logging.getLogger(__name__)


def load_service_state(settings: Settings, version: str | None = None) -> ServiceState:
    """The model the settings name (``version`` overrides theirs), warmed up, or a state that says why there is
    none (the service still starts, and ``/ready`` reports the reason)."""
    model_dir = settings.model_store_dir / settings.model_name
    if not model_dir.is_dir():
        return ServiceState(model=None, not_ready_reason=f"no model in {model_dir}")
    try:
        stored = ModelStore(settings.model_store_dir).load(settings.model_name, version or settings.model_version)
    except ModelStoreError as error:
        return ServiceState(model=None, not_ready_reason=f"{error.code}: {error}")
    logger.info("loaded model %s %s (%s)", stored.name, stored.version, stored.model.feature_set_name)
    try:
        answer_ranker = None if settings.answer_reranker is None else AnswerRanker.load(settings.answer_reranker)
    except ValueError as error:
        return ServiceState(model=None, not_ready_reason=f"answer_reranker: {error}")
    config = DetectorConfig(
        answer_ranker=answer_ranker,
        execution_ranking=settings.execution_ranking,
        split_when_all_vetoed=settings.split_when_all_vetoed,
        split_when_past_reach=settings.split_when_past_reach,
        piece_centres=settings.piece_centres,
        square_to_outline=settings.square_to_outline,
        checks=CheckConfig(
            finger_volume_veto=settings.finger_volume_veto,
            unseen_veto=settings.unseen_veto,
            across_offset_veto=settings.across_offset_veto,
            friction_cone_veto=settings.friction_cone_veto,
            hand_veto=settings.hand_veto,
            piece_edges=settings.piece_edges,
            piece_profiles=settings.piece_profiles,
        ),
    )
    detector = GraspDetector(stored.model, config)
    try:
        logger.info("detector warmed up in %.1f s", detector.warm_up())
    except NoObjectFound as error:  # e.g. a model whose rectangles do not fit the small warm-up frame
        logger.warning("detector warm-up found no grasp (%s); the first request may compile some kernels", error)
    return ServiceState(model=stored, not_ready_reason="", detector=detector)


class ModelWatcher:
    """Follows ``latest`` for one application (see the module docstring)."""

    def __init__(self, app: FastAPI, settings: Settings) -> None:
        self.app = app
        self.settings = settings
        self.store = ModelStore(settings.model_store_dir)
        self.skipped: str | None = None  # a version that failed to load, not retried until the pointer moves

    def _pointer(self) -> str | None:
        try:
            return self.store.active_version(self.settings.model_name)
        except ModelStoreError:
            return None

    def check(self) -> bool:
        """Load and swap in the version ``latest`` names, if it is new; whether a swap happened."""
        wanted = self._pointer()
        current: ServiceState = self.app.state.service
        serving = None if current.model is None else current.model.version
        if wanted is None or wanted == serving or wanted == self.skipped:
            return False
        fresh = load_service_state(self.settings, wanted)
        if fresh.model is None:
            logger.warning("not switching to %s %s: %s", self.settings.model_name, wanted, fresh.not_ready_reason)
            self.skipped = wanted
            return False
        self.app.state.service = fresh  # one assignment: requests under way keep the state they took
        self.skipped = None
        release_unused_heap()  # what loading the new version freed (the old one is freed with its last request)
        logger.info("now serving %s %s (was %s)", self.settings.model_name, wanted, serving or "none")
        return True

    async def run(self) -> None:
        """Poll until cancelled."""
        while True:
            await asyncio.sleep(self.settings.reload_interval_s)
            try:
                await asyncio.to_thread(self.check)
            except Exception:  # a watcher that dies stops following; log and keep polling
                logger.exception("checking the model pointer failed")
