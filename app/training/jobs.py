"""Training jobs as records on disk, kept apart from the web layer: ``<model store>/.jobs/<job id>/job.json`` (the
record), ``job.log`` (the worker's output) and ``config.json`` (the training config it runs).

A record moves through a small state machine, ``queued → running → succeeded | failed | cancelled``, and every
change is written atomically (temporary file, ``os.replace``). The records live beside the models, so any replica
that shares the store answers for any job. The worker (:mod:`app.training.worker`, a child process the API starts)
writes its own state and a heartbeat every ``HEARTBEAT_S``; a record still ``queued`` or ``running`` whose
heartbeat is older than ``STALE_S`` belongs to a worker that died (kill -9, a restart of its machine) and is read as
``failed`` with that reason (:meth:`JobStore.reconcile`, which every start of the service runs over all records).

One job per model name runs at a time: the submitter takes an exclusive ``flock`` on ``.jobs/<name>.lock`` and
hands the open file to the worker, so the lock lasts exactly as long as the worker lives (the kernel drops it when
the last descriptor closes, however the process ends).
"""

from __future__ import annotations

import fcntl
import json
import os
import uuid
from dataclasses import asdict, dataclass, field, replace
from datetime import UTC, datetime
from enum import StrEnum
from pathlib import Path
from typing import Any

from app.errors import TrainingJobRunning
from app.store import ModelStore

JOBS_DIR = ".jobs"
RECORD = "job.json"
LOG = "job.log"
CONFIG = "config.json"
#: A cancellation request: a file in the job's folder, so the API never races the worker for the record.
CANCEL = "cancel"
HEARTBEAT_S = 2.0
STALE_S = 30.0
LOG_TAIL_LINES = 40
#: What the lock file names while a service start clears a dead job's leftovers (held for milliseconds).
RECONCILE_HOLDER = "reconcile"


class JobState(StrEnum):
    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"

    @property
    def finished(self) -> bool:
        return self in (JobState.SUCCEEDED, JobState.FAILED, JobState.CANCELLED)


def now() -> str:
    """UTC now, ISO 8601 to the millisecond."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def _age_s(stamp: str | None) -> float:
    if stamp is None:
        return float("inf")
    return (datetime.now(UTC) - datetime.fromisoformat(stamp)).total_seconds()


@dataclass(frozen=True)
class JobRecord:
    """One training job. ``stages`` are the job's stages in order, ``stage`` the one running; ``progress`` 0–1."""

    job_id: str
    name: str
    dataset_paths: list[str]
    activate: bool
    scheduler: str | None = None
    state: JobState = JobState.QUEUED
    stages: list[str] = field(default_factory=list)
    stage: str | None = None
    progress: float = 0.0
    created_at: str = field(default_factory=now)
    started_at: str | None = None
    ended_at: str | None = None
    heartbeat_at: str | None = None
    pid: int | None = None
    host: str | None = None
    cancel_requested: bool = False
    version: str | None = None
    cross_validation: dict[str, Any] | None = None
    error: str | None = None

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "state": self.state.value}

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> JobRecord:
        known = {k: v for k, v in values.items() if k in cls.__dataclass_fields__}
        return cls(**{**known, "state": JobState(known.get("state", "queued"))})

    @property
    def stale(self) -> bool:
        """Unfinished, and no heartbeat for ``STALE_S`` (a queued job counts from its creation)."""
        if self.state.finished:
            return False
        return _age_s(self.heartbeat_at or self.created_at) > STALE_S


class JobStore:
    """The job records under ``<store>/.jobs``."""

    def __init__(self, store_root: Path) -> None:
        self.root = Path(store_root) / JOBS_DIR

    def folder(self, job_id: str) -> Path:
        if not (len(job_id) == 32 and all(c in "0123456789abcdef" for c in job_id)):
            raise KeyError(job_id)
        return self.root / job_id

    def new_id(self) -> str:
        return uuid.uuid4().hex

    def write(self, record: JobRecord) -> JobRecord:
        """Create or replace ``record`` atomically."""
        folder = self.folder(record.job_id)
        folder.mkdir(parents=True, exist_ok=True)
        temporary = folder / f".{RECORD}.tmp-{uuid.uuid4().hex}"
        temporary.write_text(json.dumps(record.as_dict(), indent=2) + "\n")
        os.replace(temporary, folder / RECORD)
        return record

    def get(self, job_id: str) -> JobRecord:
        """The record, read as ``failed`` when its worker is gone (:attr:`JobRecord.stale`); KeyError if none."""
        try:
            text = (self.folder(job_id) / RECORD).read_text()
        except FileNotFoundError:
            raise KeyError(job_id) from None
        record = JobRecord.from_dict(json.loads(text))
        if not record.cancel_requested and (self.folder(job_id) / CANCEL).exists():
            record = replace(record, cancel_requested=True)
        return self._as_failed(record) if record.stale else record

    def update(self, job_id: str, **changes: Any) -> JobRecord:
        """Read, change and write a record (the worker is its only writer while it runs)."""
        record = JobRecord.from_dict(json.loads((self.folder(job_id) / RECORD).read_text()))
        return self.write(replace(record, **changes))

    def list(self, limit: int = 50) -> list[JobRecord]:
        """The most recent records first."""
        if not self.root.is_dir():
            return []
        records = []
        for folder in self.root.iterdir():
            if (folder / RECORD).is_file():
                try:
                    records.append(self.get(folder.name))
                except (KeyError, ValueError):
                    continue  # a folder that is not a job, or a record being replaced right now
        return sorted(records, key=lambda r: r.created_at, reverse=True)[:limit]

    def reconcile(self) -> list[str]:
        """Write ``failed`` into every record whose worker is gone, and clear what a publish it was killed in left
        behind (a half-written version folder; the pointer never moved); returns their ids (run at service start)."""
        failed = []
        for record in self.list(limit=10_000):
            if record.state is JobState.FAILED and record.ended_at is None:  # read as failed, not yet written
                self.write(replace(record, ended_at=now()))
                failed.append(record.job_id)
                self._remove_stale(record.name)
        return failed

    def _remove_stale(self, name: str) -> None:
        """The store's half-written folders of ``name``, removed only while no job holds the name's lock (a
        running job's publish writes such a folder on purpose)."""
        try:
            fd = self.claim(name, RECONCILE_HOLDER)
        except TrainingJobRunning:
            return
        try:
            ModelStore(self.root.parent).remove_stale(name)
        finally:
            os.close(fd)

    def log_tail(self, job_id: str, lines: int = LOG_TAIL_LINES) -> list[str]:
        try:
            text = (self.folder(job_id) / LOG).read_text(errors="replace")
        except FileNotFoundError:
            return []
        return text.splitlines()[-lines:]

    @staticmethod
    def _as_failed(record: JobRecord) -> JobRecord:
        return replace(
            record,
            state=JobState.FAILED,
            error=record.error
            or f"the job's worker stopped without a result (no heartbeat for over {STALE_S:.0f} s: killed, or its "
            "machine restarted); the store still holds the previous active model",
        )

    # -- one job per model name ----------------------------------------------------------------------------------
    def claim(self, name: str, job_id: str) -> int:
        """An open descriptor holding the exclusive lock for ``name``, with ``job_id`` written in it; raises
        :class:`TrainingJobRunning` (with the holder's id) when another job holds it. The caller passes the
        descriptor to the worker and closes its own copy."""
        self.root.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.root / f"{name}.lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or None
            os.close(fd)
            raise TrainingJobRunning(
                f"a training job for {name!r} is running ({holder or 'id unknown'})", job_id=holder
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, job_id.encode(), 0)
        return fd
