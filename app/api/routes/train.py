"""``/train``: start a training job on dataset folders, watch it, list and cancel jobs.

A thin adapter over :mod:`app.training.launcher` and :mod:`app.training.jobs`: the job runs in a child process
(:mod:`app.training.worker`), never in this process or its thread pool, and its record lives in the model store,
so any replica sharing the store answers for it. Paths are checked before any job starts
(:mod:`app.training.dataset_paths`: under ``GRASP_DATA_ROOTS``, no traversal or escaping symlink, readable
annotations). Starting and cancelling need the operator's key when one is set; reading follows
``GRASP_API_KEY_ALL``.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path, Query, Request
from fastapi.responses import JSONResponse

from app.api.auth import ApiKeyIfAll, ApiKeyRequired
from app.api.deps import SettingsDep
from app.api.schemas import ErrorResponse, TrainAccepted, TrainJobOut, TrainJobsOut, TrainRequest
from app.errors import RequestFieldError, TrainingJobFinished, TrainingJobNotFound
from app.training.dataset_paths import check_cv_folds, check_dataset_paths
from app.training.jobs import JobRecord, JobStore
from app.training.launcher import request_cancel, submit
from app.training.train import TrainingConfig

router = APIRouter(prefix="/train", tags=["training"])

JobId = Annotated[str, Path(pattern=r"^[0-9a-f]{32}$", examples=["3f2a…"])]
ERRORS: dict[int | str, dict[str, Any]] = {
    401: {"model": ErrorResponse, "description": "X-API-Key required"},
    403: {"model": ErrorResponse, "description": "Wrong X-API-Key, or a path outside the data roots"},
    404: {"model": ErrorResponse, "description": "No such job"},
}


def _job_out(jobs: JobStore, record: JobRecord, request: Request, *, log: bool) -> TrainJobOut:
    return TrainJobOut(
        **record.as_dict(),
        status_url=str(request.url_for("train_job", job_id=record.job_id)),
        log_tail=jobs.log_tail(record.job_id) if log else None,
    )


def _record(jobs: JobStore, job_id: str) -> JobRecord:
    try:
        return jobs.get(job_id)
    except KeyError:
        raise TrainingJobNotFound(f"no training job {job_id}") from None


@router.post(
    "",
    status_code=202,
    response_model=TrainAccepted,
    summary="Start a training job",
    responses={**ERRORS, 409: {"model": ErrorResponse, "description": "A job for this name is running"}},
    dependencies=[ApiKeyRequired],
)
def start(body: TrainRequest, settings: SettingsDep, request: Request) -> JSONResponse:
    """Check the paths and the config, claim the model name, and start the job; answers at once (202)."""
    # A plain def: the path checks read the annotations from disk, off the event loop.
    checked = check_dataset_paths(body.paths, settings.data_roots)
    try:
        config = TrainingConfig.from_dict(body.config)
    except (TypeError, ValueError) as error:
        raise RequestFieldError(f"config: {error}") from None
    check_cv_folds(checked, config.cv_folds)
    record = submit(
        settings.model_store_dir,
        body.name,
        [c.path for c in checked],
        config,
        activate=body.activate,
        scheduler=settings.dask_scheduler,
    )
    url = str(request.url_for("train_job", job_id=record.job_id))
    return JSONResponse(
        status_code=202, content={"job_id": record.job_id, "status_url": url}, headers={"Location": url}
    )


@router.get("", response_model=TrainJobsOut, summary="Recent training jobs", dependencies=[ApiKeyIfAll])
def list_jobs(settings: SettingsDep, request: Request, limit: Annotated[int, Query(ge=1, le=200)] = 20) -> TrainJobsOut:
    """The most recent jobs first (no logs; ``GET /train/{job_id}`` has the tail)."""
    jobs = JobStore(settings.model_store_dir)
    return TrainJobsOut(jobs=[_job_out(jobs, r, request, log=False) for r in jobs.list(limit)])


@router.get(
    "/{job_id}",
    name="train_job",
    response_model=TrainJobOut,
    summary="A job's state, progress and log tail",
    responses=ERRORS,
    dependencies=[ApiKeyIfAll],
)
def job(job_id: JobId, settings: SettingsDep, request: Request) -> TrainJobOut:
    """State, stage and progress, times, the log's last lines; the version and CV once it succeeded."""
    jobs = JobStore(settings.model_store_dir)
    return _job_out(jobs, _record(jobs, job_id), request, log=True)


@router.delete(
    "/{job_id}",
    status_code=202,
    response_model=TrainJobOut,
    summary="Cancel a job",
    responses={**ERRORS, 409: {"model": ErrorResponse, "description": "The job has finished"}},
    dependencies=[ApiKeyRequired],
)
def cancel(job_id: JobId, settings: SettingsDep, request: Request) -> TrainJobOut:
    """Ask the job to stop; it turns ``cancelled`` within a few seconds (unless it is already publishing)."""
    jobs = JobStore(settings.model_store_dir)
    record = _record(jobs, job_id)
    if record.state.finished:
        raise TrainingJobFinished(f"job {job_id} has already {record.state.value}", state=record.state.value)
    return _job_out(jobs, request_cancel(settings.model_store_dir, job_id), request, log=False)
