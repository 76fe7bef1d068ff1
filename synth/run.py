"""A run: frames 0 … N−1 made in this process, in local worker processes, or on a Dask cluster, and written as
they come back (in any order: every file's bytes depend only on its frame, :mod:`synth.frame`).

* ``workers=1`` — here, one :class:`~synth.frame.FrameEngine` (one renderer);
* ``workers=N`` — N spawned processes (a forked EGL context is not usable), one engine each;
* ``scheduler="tcp://host:port"`` — a ``distributed`` cluster. The workers need this engine's dependencies
  (MuJoCo, numpy, OpenCV, tifffile, and pybullet/robosuite for those sources) and, for ``--objects``, the folder
  at the same path; the ``synth`` package itself is uploaded to them. Each worker thread keeps its own engine
  (an EGL context belongs to one thread): run workers with ``--nthreads 1`` and as many processes as cores.

The frames are encoded (PNG, TIFF, text) where they are made; only their bytes travel.
"""

from __future__ import annotations

import io
import platform
import resource
import sys
import tempfile
import threading
import time
import zipfile
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import replace
from itertools import islice
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from synth.collision import GripperGeometry
from synth.frame import FrameEngine
from synth.library import ObjectLibrary
from synth.settings import EngineSettings
from synth.writer import DatasetWriter, FrameFiles, encode_frame, sample_id

_process_engine: FrameEngine | None = None
_thread = threading.local()


#: Frames each local worker may have in flight (made, or made and not yet written).
IN_FLIGHT_PER_WORKER = 4


def _init_process(settings: EngineSettings) -> None:
    global _process_engine
    _process_engine = FrameEngine(settings)


def _process_frame(index: int) -> FrameFiles:
    assert _process_engine is not None
    return encode_frame(_process_engine.frame(index), _process_engine.settings.first_number)


def dask_frame(index: int, settings: EngineSettings) -> FrameFiles:
    """A Dask task: frame ``index`` with this worker thread's engine (made at its first task)."""
    engine = getattr(_thread, "engine", None)
    if engine is None or engine.settings != settings:
        if engine is not None:
            engine.close()
        engine = _thread.engine = FrameEngine(settings)
    return encode_frame(engine.frame(index), settings.first_number)


def _package_zip(folder: Path) -> Path:
    """The ``synth`` package as a zip in ``folder``, for ``Client.upload_file``."""
    package = Path(__file__).resolve().parent
    path = folder / "synth.zip"
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for source in sorted(package.glob("*.py")):
            archive.write(source, f"synth/{source.name}")
    path.write_bytes(buffer.getvalue())
    return path


def _peak_rss_mb() -> dict[str, float]:
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return {"this_process_mb": round(own, 1), "largest_child_mb": round(children, 1)}


def provenance(
    settings: EngineSettings, indices: range, library: ObjectLibrary, gripper: dict[str, Any]
) -> dict[str, Any]:
    import cv2

    from synth.scene import mujoco  # (scene sets MUJOCO_GL before MuJoCo is first imported)

    return {
        "generator": "synth (python -m synth)",
        "seed": settings.seed,
        "frames": len(indices),
        "frame_indices": [indices.start, indices.stop - 1],
        "first_sample": sample_id(settings.first_number + indices.start),
        "last_sample": sample_id(settings.first_number + indices.stop - 1),
        "gripper": gripper,
        "object_sources": library.counts(),
        "library_fingerprint": library.fingerprint(),
        "settings": settings.as_dict(),
        "versions": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "mujoco": mujoco.__version__,
            "opencv": cv2.__version__,
        },
    }


def generate(
    settings: EngineSettings,
    frames: int,
    out: Path,
    *,
    start: int = 0,
    workers: int = 1,
    scheduler: str | None = None,
    overwrite: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Make frames ``start`` … ``start + frames − 1`` and write them into ``out``; returns a summary (counts,
    seconds, peak memory)."""
    if frames < 1 or start < 0:
        raise ValueError(f"--frames must be at least 1 and --start not negative, got {frames} and {start}")
    indices = range(start, start + frames)
    sample_id(settings.first_number + indices.stop - 1)  # refuses numbers past the reader's eight digits
    library = ObjectLibrary(settings.sources, Path(settings.user_objects) if settings.user_objects else None)
    settings = replace(settings, library_fingerprint=library.fingerprint())
    engine_here = FrameEngine(settings) if workers == 1 and scheduler is None else None
    gripper = GripperGeometry.preset(settings.gripper).as_dict()
    writer = DatasetWriter(out, settings.name, overwrite=overwrite)
    record = provenance(settings, indices, library, gripper)
    writer.start(record)
    started = time.perf_counter()
    bar = tqdm(total=frames, unit="frame", disable=not progress, file=sys.stderr, dynamic_ncols=True)
    try:
        if engine_here is not None:
            for index in indices:
                writer.write(encode_frame(engine_here.frame(index), settings.first_number))
                bar.update()
            engine_here.close()
        elif scheduler is None:
            context = get_context("spawn")
            pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_init_process, initargs=(settings,))
            with pool:
                # A bounded window of frames in flight, each dropped once written: all of them submitted at once
                # kept every finished frame's bytes alive in its future (5,000 frames: a 6.1 GB parent process).
                pending = iter(indices)
                window = {
                    pool.submit(_process_frame, index) for index in islice(pending, IN_FLIGHT_PER_WORKER * workers)
                }
                while window:
                    done, window = wait(window, return_when=FIRST_COMPLETED)
                    for future in done:
                        writer.write(future.result())
                        bar.update()
                    window |= {pool.submit(_process_frame, index) for index in islice(pending, len(done))}
        else:
            from distributed import Client
            from distributed import as_completed as dask_completed

            with Client(scheduler) as client, tempfile.TemporaryDirectory() as scratch:
                client.upload_file(str(_package_zip(Path(scratch))))
                keys = [f"synth-{settings.seed}-{settings.first_number + i}" for i in indices]
                futures = client.map(dask_frame, list(indices), settings=settings, key=keys, pure=False)
                for future in dask_completed(futures):
                    writer.write(future.result())
                    future.release()
                    bar.update()
    finally:
        bar.close()
    seconds = time.perf_counter() - started
    counts = writer.finish(record)
    return {
        **counts,
        "seconds": round(seconds, 2),
        "seconds_per_frame": round(seconds / frames, 3),
        "workers": workers if scheduler is None else f"dask {scheduler}",
        "peak_rss": _peak_rss_mb(),
        "out": str(out),
    }
