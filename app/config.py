"""Service settings: one pydantic-settings class, read from ``GRASP_*`` environment variables."""

from __future__ import annotations

import logging
import os
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

#: Requests that may wait per detection slot by default. A waiting request holds a connection and nothing else (the
#: gate sits before its body is read), and waits at most ``queue_timeout_s``: a deep queue is cheap, and with several
#: uvicorn workers sharing a port the kernel spreads connections unevenly (at 4 per slot, 16 clients on 2 workers
#: got 503s: reports/load_runs/load_2026-12-16_queue4.json).
QUEUE_PER_SLOT = 16


def available_cores() -> int:
    """The cores this process may run on (its affinity where the OS says, else every core)."""
    if hasattr(os, "sched_getaffinity"):  # Linux; not macOS or Windows
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


class Settings(BaseSettings):
    """Everything the service can be configured with; each field is ``GRASP_<NAME>`` in the environment."""

    model_config = SettingsConfigDict(env_prefix="GRASP_", frozen=True)

    model_store_dir: Path = Field(default=Path("model_store"), description="Root of the model store.")
    model_name: str = Field(default="grasp-forest", min_length=1, description="Model to load at start-up.")
    model_version: str = Field(default="latest", min_length=1, description="Version to load, or 'latest'.")
    max_upload_bytes: int = Field(default=32 * 1024 * 1024, gt=0, description="Largest accepted upload.")
    max_pixels: int = Field(
        default=4096 * 4096,
        gt=0,
        le=8192 * 8192,
        description="Most pixels an uploaded image may announce in its header (checked before decoding).",
    )
    heap_mmap_threshold_mb: int = Field(
        default=32,
        ge=0,
        le=32,  # glibc's largest
        description="Arrays below this size reuse the heap a previous request freed instead of a fresh mmap "
        "(app/api/memory.py); 0 = glibc's default.",
    )
    heap_arenas: int = Field(
        default=1,
        ge=0,
        le=1024,
        description="malloc arenas the service's threads share (app/api/memory.py): one keeps the heap a burst of "
        "large frames frees where the idle trim returns it; 0 = glibc's default (eight per core).",
    )
    detection_threads: int | None = Field(
        default=None,
        ge=1,
        description="Threads one detection may use (the request's own included); unset = one per available core.",
    )
    max_concurrency: int = Field(
        default_factory=available_cores,
        ge=1,
        le=256,
        description="Detections (POST /grasp) run at once; default one per available core.",
    )
    max_queue: int | None = Field(
        default=None,
        ge=0,
        le=10_000,
        description="Requests that may wait for a detection slot; unset = 16 × max_concurrency. Past it: 503.",
    )
    queue_timeout_s: float = Field(
        default=10.0, gt=0, le=600, description="Longest wait for a detection slot before a 503 with Retry-After."
    )
    request_timeout_s: float | None = Field(
        default=10.0,
        gt=0,
        le=600,
        description="A detection's time budget in seconds, checked between its stages (unset: no budget).",
    )
    search_per_opening: bool = Field(
        default=True,
        description="Share the first step's candidates out among the searched openings (app/core/search.py); "
        "false: its plain top candidates, as before (the thesis's search).",
    )
    execution_ranking: bool = Field(
        default=True,
        description="Let a model's execution stage (app/core/execution_ranking.py) order the answer when a request "
        "has a gripper and intrinsics; false: the forest's ranking, as models without the stage answer.",
    )
    finger_volume_veto: bool = Field(
        default=True,
        description="Veto a grasp whose fingers' volumes in 3-D hold an object point (app/core/finger_volume.py), "
        "with a gripper and intrinsics (the default since its study on v0009, reports/studies/finger_volume_v0009/); "
        "false: finger_volume_clearance_m is reported only.",
    )
    unseen_veto: bool = Field(
        default=False,
        description="Veto a grasp whose fingers' volumes another object hides from the camera "
        "(app/core/unseen_volume.py), with a gripper and intrinsics; false: unseen_share is reported only.",
    )
    across_offset_veto: bool = Field(
        default=True,
        description="Veto a grasp whose across_offset_fraction exceeds sin 43.5° (app/core/grasp_checks.py: near an "
        "object's end, or off a round object's axis, the pads slide or pivot off), with a gripper and intrinsics "
        "(the default since its study, reports/studies/across_offset/); false: the fraction is reported only.",
    )
    friction_cone_veto: bool = Field(
        default=False,
        description="Veto a grasp whose antipodal_deg exceeds the friction cone, atan 0.95 (app/core/grasp_checks.py: "
        "contacts whose normals lie outside it cannot hold by friction), with a gripper; false: the angle is reported "
        "only. Off until its study (reports/studies/friction_cone_paired/).",
    )
    hand_veto: bool = Field(
        default=False,
        description="Veto a grasp whose gripper's hand (given by the request's gripper) meets an object point on "
        "the way down, hand_clearance_m below zero (app/core/hand_volume.py); false: it is reported only. Off until "
        "its study (reports/studies/hand_volume_paired/).",
    )
    split_when_all_vetoed: bool = Field(
        default=True,
        description="With a gripper, when every candidate of every object is vetoed, split the objects where they "
        "touch (app/core/touching.py) and search again; the split's answer is used only when it has an executable "
        "grasp (the answer's touching_split says so; the default since its study, reports/studies/split_fallback/). "
        "False: the all-vetoed answer as it is.",
    )
    split_when_past_reach: bool = Field(
        default=False,
        description="With a gripper, when the best grasp's object reaches past the edge checks' 5 cm on both sides "
        "across its closing axis (touching neighbours seen as one blob), split the objects where they touch and "
        "search again, as split_when_all_vetoed does (touching_split: past_reach).",
    )
    piece_centres: bool = Field(
        default=True,
        description="With a gripper and intrinsics, cut the searched object's blob where its depth jumps or folds "
        "(app/core/touching.py) and measure each grasp's centre_offset_m from the top of the piece under its "
        "centre, not the whole blob's (touching objects seen as one; the default since its study, "
        "reports/studies/piece_centres/). False: from the blob's top, as before.",
    )
    piece_edges: bool = Field(
        default=False,
        description="With GRASP_PIECE_CENTRES, also measure edge_margin_m and across_offset_fraction (and so the "
        "across-offset veto) on the points of the piece under each grasp's centre, not the whole blob's. Off until "
        "its study (reports/studies/piece_edges/).",
    )
    piece_profiles: bool = Field(
        default=False,
        description="With GRASP_PIECE_CENTRES, sample each grasp's pad band on the piece under its centre, not the "
        "whole blob: its re-centring, width, top and antipodal_deg are that piece's, and the other pieces stay "
        "obstacles. Off until its study (reports/studies/piece_profiles/).",
    )
    square_to_outline: bool = Field(
        default=False,
        description="With a gripper and intrinsics, square each executable candidate to the object's outline "
        "(app/core/squaring.py: turned and moved across its axis so its contacts meet the outline square on, kept "
        "where that lowers antipodal_deg and nothing vetoes it) before the execution stage orders them; the answer's "
        "recentred rectangle is the squared one and checks.squared_turn_deg says so. Off until its study "
        "(reports/studies/square_to_outline/).",
    )
    answer_reranker: Path | None = Field(
        default=None,
        description="A JSON file of an answer re-ranker (app/core/answer_ranking.py, fitted by "
        "studies/fit_answer_reranker.py on a robot's executions of the service's first answers): with a gripper, "
        "the first five distinct answers are re-ordered by its probability, answer_probability. None: off.",
    )
    log_level: str = Field(default="INFO", description="Python logging level name, in any case.")
    log_format: Literal["json", "text"] = Field(
        default="json", description="'json': one JSON object per line with the request id; 'text': plain lines."
    )
    data_roots: Annotated[tuple[Path, ...], NoDecode] = Field(
        default=(),
        description=(
            "Folders whose datasets /train may read, separated by ':' (os.pathsep); none (the default) disables "
            "training through the API."
        ),
    )
    reload_interval_s: float = Field(
        default=2.0,
        ge=0.0,
        description="How often to check the store's latest pointer and switch to a new version (0: never).",
    )
    dask_scheduler: str | None = Field(
        default=None,
        description="Dask scheduler address (tcp://host:8786) for jobs started by /train; unset: the worker's cores.",
    )
    api_key: SecretStr | None = Field(
        default=None,
        description="When set, /train and model activation need it in the X-API-Key header.",
    )
    api_key_all: bool = Field(
        default=False, description="With api_key set: every endpoint needs the key, /grasp and /health included."
    )

    @property
    def queue_limit(self) -> int:
        """Requests that may wait for a detection slot (``max_queue``, or :data:`QUEUE_PER_SLOT` per slot)."""
        return QUEUE_PER_SLOT * self.max_concurrency if self.max_queue is None else self.max_queue

    @field_validator("log_level", mode="before")
    @classmethod
    def _level_in_any_case(cls, value: Any) -> Any:
        """``warning`` (uvicorn's spelling) as well as ``WARNING``; an unknown name is refused here, not at start."""
        if isinstance(value, str):
            name = value.strip().upper()
            if name not in logging.getLevelNamesMapping():
                raise ValueError(f"unknown log level {value!r}; one of DEBUG, INFO, WARNING, ERROR, CRITICAL")
            return name
        return value

    @field_validator("data_roots", mode="before")
    @classmethod
    def _split_roots(cls, value: Any) -> Any:
        """``GRASP_DATA_ROOTS=/data/a:/data/b`` as the shell writes a search path (empty parts ignored)."""
        if isinstance(value, str):
            return tuple(Path(part) for part in value.split(os.pathsep) if part.strip())
        return value

    @field_validator("api_key", mode="before")
    @classmethod
    def _empty_key_is_none(cls, value: Any) -> Any:
        """An empty ``GRASP_API_KEY=`` means no key, not a key anyone matches by sending nothing."""
        return None if isinstance(value, str) and not value.strip() else value


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings, built once; tests call ``get_settings.cache_clear()`` or override the dep."""
    return Settings()
