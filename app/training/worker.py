"""The ``/train`` worker: ``python -m app.training.worker <store>/.jobs/<job id>``, started by
:func:`app.training.launcher.submit` as a child process, never inside the API's process.

It runs :func:`app.training.pipeline.train_and_publish` on the job's datasets and config and keeps the job's record
(:mod:`app.training.jobs`) current: ``running`` with its pid, each stage with the progress so far, a heartbeat every
``HEARTBEAT_S``, and at the end ``succeeded`` (the published version and its detection CV: top-1 on held-out
images, by object where the datasets name their objects) or ``failed`` (the error).
A cancellation is a file, ``cancel``, in the job's folder (so the API never races the worker for the record): the
heartbeat sees it and ends the process as ``cancelled``, unless publishing has begun, which then completes.
"""

from __future__ import annotations

import logging
import os
import socket
import sys
import threading
import traceback
from pathlib import Path

from app.training.allocator import keep_freed_memory
from app.training.backend import parallel_backend
from app.training.jobs import CANCEL, CONFIG, HEARTBEAT_S, JobState, JobStore, now
from app.training.pipeline import job_stages, train_and_publish
from app.training.train import TrainingConfig

#: Exit status of a cancelled worker (0 succeeded, 1 failed).
CANCELLED_EXIT = 3


class _Worker:
    def __init__(self, job_dir: Path) -> None:
        self.job_dir = job_dir
        self.job_id = job_dir.name
        self.jobs = JobStore(job_dir.parent.parent)
        self.guard = threading.Lock()  # one writer of the record at a time, and publishing vs cancelling
        self.publishing = False
        self.stages: list[str] = []

    def _heartbeat(self) -> None:
        while True:
            with self.guard:
                if (self.job_dir / CANCEL).exists() and not self.publishing:
                    self.jobs.update(self.job_id, state=JobState.CANCELLED, ended_at=now(), error="cancelled")
                    logging.getLogger(__name__).warning("cancelled")
                    os._exit(CANCELLED_EXIT)  # mid-computation: nothing of this job's is worth finishing
                self.jobs.update(self.job_id, heartbeat_at=now())
            threading.Event().wait(HEARTBEAT_S)

    def _on_stage(self, stage: str) -> None:
        with self.guard:
            self.publishing = stage == "publishing"
            done = self.stages.index(stage) if stage in self.stages else 0
            self.jobs.update(self.job_id, stage=stage, progress=round(done / max(len(self.stages), 1), 3))
        print(f"stage: {stage}", flush=True)

    def run(self) -> int:
        record = self.jobs.update(
            self.job_id,
            state=JobState.RUNNING,
            started_at=now(),
            heartbeat_at=now(),
            pid=os.getpid(),
            host=socket.gethostname(),
        )
        try:
            config = TrainingConfig.from_file(self.job_dir / CONFIG)
            self.stages = job_stages(config, cv=True)
            self.jobs.update(self.job_id, stages=self.stages)
            threading.Thread(target=self._heartbeat, name="heartbeat", daemon=True).start()
            backend = f"dask {record.scheduler}" if record.scheduler else "local"
            with parallel_backend(record.scheduler):
                result = train_and_publish(
                    [Path(p) for p in record.dataset_paths],
                    config,
                    store=self.jobs.root.parent,
                    name=record.name,
                    activate=record.activate,
                    on_stage=self._on_stage,
                    cv="detection",
                    cv_split="auto",
                    extra_metadata={"training_job": self.job_id, "parallel_backend": backend},
                )
        except Exception as error:  # the record must say why, whatever went wrong
            traceback.print_exc()
            with self.guard:
                self.jobs.update(
                    self.job_id, state=JobState.FAILED, ended_at=now(), error=f"{type(error).__name__}: {error}"
                )
            return 1
        cv = result.cross_validation
        # Logged before the record says succeeded: whoever sees that state finds the line in the job's log tail.
        print(f"published {record.name} {result.published.version}", flush=True)
        with self.guard:
            self.jobs.update(
                self.job_id,
                state=JobState.SUCCEEDED,
                ended_at=now(),
                progress=1.0,
                stage=None,
                version=result.published.version,
                cross_validation=cv,
            )
        return 0


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m app.training.worker <store>/.jobs/<job id>", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    return _Worker(Path(args[0])).run()


if __name__ == "__main__":
    keep_freed_memory()  # a training process, not a caller of main() (app.training.allocator)
    raise SystemExit(main())
