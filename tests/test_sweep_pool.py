"""The sweep's process pool (mmocap.sweep_pool): a dead worker fails only the task it held."""

import os
import signal
import time
from concurrent.futures import as_completed

import pytest

from mmocap.sweep_pool import ProcessPool, WorkerDied


def doubled_unless_killed(value):
    """``2 * value``; the worker kills itself (SIGKILL, as the out-of-memory killer does) for 3."""
    if value == 3:
        os.kill(os.getpid(), signal.SIGKILL)
    if value == 5:
        raise ValueError("five is refused")
    time.sleep(0.2)  # the tasks after the kill are still queued when the pool learns of it
    return 2 * value, os.getpid()


def slow(seconds):
    time.sleep(seconds)
    return os.getpid()


def test_a_killed_worker_fails_only_its_task_and_is_replaced():
    pool = ProcessPool(2)
    try:
        futures = {pool.submit(doubled_unless_killed, value): value for value in (3, 0, 1, 2, 4, 5, 6, 7)}
        outcomes = {}
        for future in as_completed(futures):
            value = futures[future]
            outcomes[value] = future.exception() or future.result()[0]
    finally:
        pool.shutdown()
    assert isinstance(outcomes.pop(3), WorkerDied) and isinstance(outcomes.pop(5), ValueError)
    assert outcomes == {value: 2 * value for value in (0, 1, 2, 4, 6, 7)}  # the tasks after the kill ran too


def test_the_dead_workers_message_says_how_it_died():
    pool = ProcessPool(1)
    try:
        died = pool.submit(doubled_unless_killed, 3).exception(timeout=60)
        after = pool.submit(doubled_unless_killed, 4).result(timeout=60)
    finally:
        pool.shutdown()
    assert str(died).startswith("its worker process died (killed by SIGKILL) before the run ended")
    assert died.exitcode == -signal.SIGKILL and after[0] == 8 and after[1] != os.getpid()


def test_terminate_stops_running_workers_at_once():
    pool = ProcessPool(2)
    futures = [pool.submit(slow, 60) for _ in range(3)]
    time.sleep(3)  # both workers started and busy
    started = time.monotonic()
    pool.shutdown(terminate=True)
    assert time.monotonic() - started < 20
    assert futures[2].cancelled()  # never started
    assert len(list(as_completed(futures, timeout=10))) == 3  # and a waiter hears of the cancel
    assert all(isinstance(future.exception(timeout=1), WorkerDied) for future in futures[:2])


@pytest.mark.parametrize("workers", [1, 3])
def test_every_task_runs_once(workers):
    pool = ProcessPool(workers)
    try:
        futures = [pool.submit(doubled_unless_killed, value) for value in (0, 1, 2)]
        results = sorted(future.result()[0] for future in as_completed(futures))
    finally:
        pool.shutdown()
    assert results == [0, 2, 4]
