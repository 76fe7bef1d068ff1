from __future__ import annotations

import threading
from collections.abc import Iterator

import numpy as np
import pytest

from app.core import parallel
from app.core.detector import GraspDetector
from app.training.train import ForestConfig, TrainingConfig, train_model
from tests.factories import make_scene


@pytest.fixture
def two_threads() -> Iterator[None]:
    parallel.set_threads(2)
    yield
    parallel.set_threads(None)


def test_run_all_returns_results_in_task_order(two_threads) -> None:
    assert parallel.run_all([lambda k=k: k * k for k in range(5)]) == [0, 1, 4, 9, 16]
    assert parallel.run_all([]) == []


def test_run_all_uses_the_caller_and_a_worker(two_threads) -> None:
    barrier = threading.Barrier(2, timeout=5)  # only passes when both tasks run at the same time

    def meet() -> str:
        barrier.wait()
        return threading.current_thread().name

    names = parallel.run_all([meet, meet])
    assert names[0] == threading.current_thread().name and names[1].startswith("grasp-core")


def test_run_all_raises_a_tasks_error_once_none_runs(two_threads) -> None:
    running = []

    def fail() -> None:
        raise KeyError("boom")

    def slow() -> None:
        running.append(True)
        threading.Event().wait(0.05)
        running.pop()

    with pytest.raises(KeyError, match="boom"):
        parallel.run_all([slow, fail])
    assert running == []
    for _ in range(5):  # the slow task is either never started or has finished when the error comes
        with pytest.raises(KeyError, match="boom"):
            parallel.run_all([fail, slow])
        assert running == []


@pytest.mark.parametrize("count", [0, 1, 2, 7, 64])
def test_for_each_calls_every_item_once(two_threads, count: int) -> None:
    seen = np.zeros(count, dtype=int)

    def visit(i: int) -> None:
        seen[i] += 1

    parallel.for_each(visit, count)
    assert seen.tolist() == [1] * count


def test_work_inside_a_worker_runs_serially(two_threads) -> None:
    def nested() -> list[str]:
        return parallel.run_all([lambda: threading.current_thread().name] * 3)

    inner = parallel.run_all([lambda: [], nested])[1]
    assert len(inner) == 3 and all(name.startswith("grasp-core") for name in inner)


def test_one_thread_is_serial() -> None:
    parallel.set_threads(1)
    try:
        assert parallel.threads() == 1
        assert set(parallel.run_all([lambda: threading.current_thread().name] * 2)) == {threading.current_thread().name}
    finally:
        parallel.set_threads(None)


def test_thread_count_is_validated() -> None:
    with pytest.raises(ValueError, match="at least 1"):
        parallel.set_threads(0)
    assert parallel.threads() == parallel.available_cores()


def test_detection_does_not_depend_on_the_thread_count(two_threads) -> None:
    samples = [make_scene(seed=500 + k, n_objects=1, sample_id=f"p{k}").sample for k in range(4)]
    model = train_model(samples, TrainingConfig(forest=ForestConfig(n_estimators=8), n_jobs=1, search_rounds=1))[0]
    detector = GraspDetector(model)
    frame = make_scene(seed=600, n_objects=1).sample.frame
    results = []
    for threads in (1, 2, 3):
        parallel.set_threads(threads)
        detection, candidates = detector.detect_with_candidates(frame)
        results.append((candidates.params, candidates.scores, [(g.rectangle, g.probability) for g in detection.grasps]))
    for params, scores, grasps in results[1:]:
        np.testing.assert_array_equal(params, results[0][0])
        np.testing.assert_array_equal(scores, results[0][1])
        assert grasps == results[0][2]


def test_a_busy_pool_does_not_hold_up_the_caller(two_threads) -> None:
    release = threading.Event()
    blocker = parallel._worker_pool().submit(release.wait, 5)  # the pool's one worker is busy elsewhere
    try:
        names = parallel.run_all([lambda: threading.current_thread().name] * 3)
        assert names == [threading.current_thread().name] * 3  # taken back and run by the caller
        seen = []
        parallel.for_each(seen.append, 5)
        assert sorted(seen) == [0, 1, 2, 3, 4]
    finally:
        release.set()
    assert blocker.result() is True
