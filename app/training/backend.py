"""Where a training job's parallel work runs: on this machine's cores (joblib's threads, the default), or on a
Dask cluster through joblib's Dask backend, given the scheduler's address (``--scheduler tcp://host:8786``,
``GRASP_DASK_SCHEDULER`` for jobs started by ``/train``).

What goes to the cluster is what the job runs through joblib: the per-image features and labelling
(:func:`app.training.labelled_features.training_rows`, the search rounds included) and the forests' trees
(:class:`app.core.forest.WeightedRandomForestClassifier`), in every fit — the CV folds' and the ranking study's
too. The results come back in order and every random draw is seeded per image and per tree, so the cluster makes
the same model as one machine (``GraspModel.fingerprint``; tests/training/test_backend.py checks it).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import joblib


@contextmanager
def parallel_backend(scheduler: str | None) -> Iterator[None]:
    """Run the block's joblib work on the Dask cluster at ``scheduler`` (an address such as ``tcp://host:8786``),
    or as usual when it is ``None``. Needs the ``dask`` extra (``distributed``) only when a scheduler is given."""
    if not scheduler:
        yield
        return
    try:
        from dask.distributed import Client  # an optional dependency: imported only when a cluster is asked for
    except ImportError as error:
        raise RuntimeError(
            "a Dask scheduler was given but dask.distributed is not installed: pip install '.[dask]'"
        ) from error
    with Client(scheduler) as _client, joblib.parallel_config(backend="dask"):
        yield
