"""Start a training job: claim the model name's lock, write the job's record and config, and start the worker
(:mod:`app.training.worker`) as a child process in a session of its own, holding the lock. Nothing here runs the
training; the caller (the ``/train`` route) returns at once."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

from app.errors import TrainingJobRunning
from app.training.jobs import CANCEL, CONFIG, LOG, RECONCILE_HOLDER, JobRecord, JobStore
from app.training.train import TrainingConfig

#: The module ``python -m`` runs as the worker (tests put one in its place that stops mid-publish).
WORKER_MODULE = "app.training.worker"


#: How long a submission waits for a finished job's worker to exit and let go of the name's lock.
EXIT_WAIT_S = 10.0


def _claim(jobs: JobStore, name: str, job_id: str) -> int:
    """The name's lock. A worker writes its final state and then exits, and the lock goes with the process: in
    between, the holder's record already says it finished, so wait for the exit rather than answer 409."""
    deadline = time.monotonic() + EXIT_WAIT_S
    while True:
        try:
            return jobs.claim(name, job_id)
        except TrainingJobRunning as running:
            holder = running.fields.get("job_id")
            try:
                finished = holder == RECONCILE_HOLDER or (holder is not None and jobs.get(holder).state.finished)
            except KeyError:
                finished = False
            if not finished or time.monotonic() > deadline:
                raise
            time.sleep(0.05)


def submit(
    store_root: Path,
    name: str,
    dataset_paths: Sequence[Path],
    config: TrainingConfig,
    *,
    activate: bool = True,
    scheduler: str | None = None,
) -> JobRecord:
    """Queue a job and start its worker (its parallel work on the Dask cluster at ``scheduler``, when given);
    raises :class:`TrainingJobRunning` while one runs for ``name``."""
    jobs = JobStore(store_root)
    job_id = jobs.new_id()
    lock_fd = _claim(jobs, name, job_id)
    try:
        record = jobs.write(
            JobRecord(
                job_id=job_id,
                name=name,
                dataset_paths=[str(p) for p in dataset_paths],
                activate=activate,
                scheduler=scheduler,
            )
        )
        folder = jobs.folder(job_id)
        (folder / CONFIG).write_text(json.dumps(config.as_dict(), indent=2) + "\n")
        with (folder / LOG).open("ab") as log:
            process = subprocess.Popen(
                [sys.executable, "-m", WORKER_MODULE, str(folder)],
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                pass_fds=(lock_fd,),  # held, unused, until the worker ends: that is the lock's lifetime
                start_new_session=True,  # a signal to the API's process group does not reach the job
                cwd=Path.cwd(),
            )
    finally:
        os.close(lock_fd)  # the worker's inherited copy keeps the lock
    # Reap the child when it ends, so it does not linger as a zombie of the API's process.
    threading.Thread(target=process.wait, name=f"reap-{job_id[:8]}", daemon=True).start()
    return record


def request_cancel(store_root: Path, job_id: str) -> JobRecord:
    """Ask a job to stop (its worker sees the request within a heartbeat); returns its record as it stands."""
    jobs = JobStore(store_root)
    record = jobs.get(job_id)
    if record.state.finished:
        return record
    (jobs.folder(job_id) / CANCEL).touch()
    return jobs.get(job_id)
