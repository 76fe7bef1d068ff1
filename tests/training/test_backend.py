"""The training job on a Dask cluster (two worker processes) makes the model it makes on this machine."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest

from app.training.backend import parallel_backend
from app.training.train import ForestConfig, TrainingConfig, train_model
from tests.factories import make_scene

distributed = pytest.importorskip("distributed", reason="the dask extra (dask.distributed) is not installed")


@pytest.fixture(scope="module")
def cluster() -> Iterator[distributed.LocalCluster]:
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
    ) as local:
        yield local


def test_the_cluster_makes_the_same_model_as_this_machine(cluster: distributed.LocalCluster) -> None:
    samples = [make_scene(seed=900 + k, small=True, n_objects=1, sample_id=f"d{k}").sample for k in range(4)]
    config = TrainingConfig(forest=ForestConfig(n_estimators=8), search_rounds=1, ranking_folds=2, seed=5)
    local_model, local_rows = train_model(samples, config)
    with (
        distributed.Client(cluster.scheduler_address) as observer,
        distributed.get_task_stream(observer) as stream,
        parallel_backend(cluster.scheduler_address),
    ):
        dask_model, dask_rows = train_model(samples, config)
    tasks = stream.data
    assert len(tasks) > 0, "nothing ran on the cluster"
    assert {task["worker"] for task in tasks} == set(cluster.scheduler_info["workers"]), "both workers took work"
    np.testing.assert_array_equal(local_rows.features, dask_rows.features)
    assert dask_model.fingerprint() == local_model.fingerprint()
    probe = np.random.default_rng(0).random((20, local_rows.features.shape[1])).astype(np.float32)
    np.testing.assert_array_equal(local_model.probability(probe), dask_model.probability(probe))
    # The fingerprint tells models apart: another seed, another model.
    assert train_model(samples, replace(config, seed=6))[0].fingerprint() != local_model.fingerprint()


def test_no_scheduler_is_this_machine() -> None:
    with parallel_backend(None):
        from joblib.parallel import get_active_backend

        backend, _ = get_active_backend()
    assert "Dask" not in type(backend).__name__
