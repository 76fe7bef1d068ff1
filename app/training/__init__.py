"""Offline jobs: feature reports, training, model selection and evaluation (``python -m app.training …``).

Every ``python -m app.training…`` command imports this package before anything loads numpy, so it is where their
processes set OpenBLAS's thread timeout (read once, when the library loads), unless the environment already
sets one: after a BLAS call, OpenBLAS's threads spin for up to 2^28 cycles by default before they sleep, and
beside the forest's and the feature extraction's threads on a few cores that spinning takes their CPU time. 2^4
cycles puts them to sleep at once. The thread count, and so every sum and every model, stays the same; training the
shipped data took less CPU time and wall time with it (``reports/bench_runs/train_blas_timeout_*``). A process that
loaded numpy before importing this package (the service, which imports the training's job records; a test run)
keeps its own timeout; the training workers it starts are processes of their own and set it.
"""

import os

OPENBLAS_THREAD_TIMEOUT = "4"  # OpenBLAS's minimum: 2^4 cycles
os.environ.setdefault("OPENBLAS_THREAD_TIMEOUT", OPENBLAS_THREAD_TIMEOUT)
