from __future__ import annotations

import os
import signal
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from app.errors import TrainingJobRunning
from app.training import jobs as jobs_module
from app.training.jobs import JobRecord, JobState, JobStore, now


def _record(store: JobStore, **changes: object) -> JobRecord:
    record = JobRecord(job_id=store.new_id(), name="grasp-forest", dataset_paths=["/data/x"], activate=True)
    return store.write(replace(record, **changes))


def test_records_round_trip_and_list_newest_first(tmp_path: Path) -> None:
    store = JobStore(tmp_path)
    first = _record(store, created_at="2026-12-16T10:00:00.000+00:00", state=JobState.SUCCEEDED)
    second = _record(store, created_at="2026-12-16T11:00:00.000+00:00", state=JobState.SUCCEEDED)
    assert store.get(first.job_id) == first
    assert [r.job_id for r in store.list()] == [second.job_id, first.job_id]
    updated = store.update(first.job_id, version="v0002")
    assert store.get(first.job_id).version == "v0002" == updated.version
    assert not list(store.folder(first.job_id).glob(".*tmp*")), "no temporary file left behind"


@pytest.mark.parametrize("job_id", ["../../etc", "x" * 32, "", "0" * 31])
def test_job_ids_name_only_job_folders(tmp_path: Path, job_id: str) -> None:
    with pytest.raises(KeyError):
        JobStore(tmp_path).get(job_id)


def test_a_job_without_a_heartbeat_reads_as_failed_and_reconcile_writes_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    store = JobStore(tmp_path)
    alive = _record(store, state=JobState.RUNNING, heartbeat_at=now())
    dead = _record(store, state=JobState.RUNNING, heartbeat_at="2026-12-16T10:00:00.000+00:00")
    done = _record(store, state=JobState.SUCCEEDED, heartbeat_at="2026-12-16T10:00:00.000+00:00")
    assert store.get(alive.job_id).state is JobState.RUNNING
    assert store.get(done.job_id).state is JobState.SUCCEEDED
    read = store.get(dead.job_id)
    assert read.state is JobState.FAILED and "without a result" in (read.error or "")
    assert store.reconcile() == [dead.job_id]
    assert store.get(dead.job_id).ended_at is not None and store.reconcile() == []
    monkeypatch.setattr(jobs_module, "STALE_S", -1.0)  # any age is stale now: a live record would read as failed
    assert store.get(alive.job_id).state is JobState.FAILED


def test_one_job_per_name_and_the_lock_lives_with_the_holder(tmp_path: Path) -> None:
    store = JobStore(tmp_path)
    fd = store.claim("grasp-forest", "a" * 32)
    holder = subprocess.Popen(
        [sys.executable, "-c", "import time; time.sleep(60)"], pass_fds=(fd,), start_new_session=True
    )
    os.close(fd)  # as the launcher does: only the child holds it now
    try:
        with pytest.raises(TrainingJobRunning) as refused:
            store.claim("grasp-forest", "b" * 32)
        assert refused.value.fields == {"job_id": "a" * 32}
        os.close(store.claim("other-name", "c" * 32))  # names are independent
    finally:
        holder.send_signal(signal.SIGKILL)  # however the holder ends, the kernel drops its lock
        holder.wait()
    os.close(store.claim("grasp-forest", "d" * 32))


def test_the_worker_logs_its_version_before_its_record_says_succeeded(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Whoever reads the record as succeeded must find the published line in the job's log (the worker's stdout)."""
    from types import SimpleNamespace

    from app.training import worker as worker_module

    store = JobStore(tmp_path)
    record = _record(store)
    (store.folder(record.job_id) / jobs_module.CONFIG).write_text("{}")
    result = SimpleNamespace(published=SimpleNamespace(version="v0007"), cross_validation=None)
    monkeypatch.setattr(worker_module, "train_and_publish", lambda *args, **kwargs: result)
    monkeypatch.setattr(worker_module._Worker, "_heartbeat", lambda self: None)
    logged_when_succeeded: list[str] = []
    real_update = JobStore.update

    def update(self: JobStore, job_id: str, **changes: object) -> JobRecord:
        if changes.get("state") == JobState.SUCCEEDED:
            logged_when_succeeded.append(capsys.readouterr().out)
        return real_update(self, job_id, **changes)

    monkeypatch.setattr(JobStore, "update", update)
    assert worker_module._Worker(store.folder(record.job_id)).run() == 0
    assert store.get(record.job_id).state == JobState.SUCCEEDED
    assert len(logged_when_succeeded) == 1 and "published grasp-forest v0007" in logged_when_succeeded[0]
