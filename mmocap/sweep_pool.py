"""The sweep's local process pool, in which a dead worker fails only the run it held.

``concurrent.futures.ProcessPoolExecutor`` breaks as a whole when one worker dies (the kernel's
out-of-memory killer, a ``kill -9``): every pending future fails with ``BrokenProcessPool``,
runs not yet started among them, and the pool cannot be used again. Here each of the ``workers``
slots is a thread that owns one spawned worker process and hands it one task at a time through a
pipe, waiting for the answer or the process's end: a worker that dies fails its own task with
:class:`WorkerDied`, and the slot starts a fresh worker for its next task, so the sweep goes on.

Workers are spawned interpreters (no numba thread pool or open files inherited) that ignore
Ctrl-C, which the sweep handles: :meth:`ProcessPool.shutdown` with ``terminate`` stops them.
"""

from __future__ import annotations

import multiprocessing
import queue
import signal
import threading
from collections.abc import Callable
from concurrent.futures import Future
from multiprocessing.connection import wait
from typing import Any

from mmocap.errors import MmocapError


class WorkerDied(MmocapError):
    """The worker process running a task ended before it answered (killed, or crashed)."""

    def __init__(self, exitcode: int | None):
        self.exitcode = exitcode
        if exitcode is not None and exitcode < 0:
            try:
                how = f"killed by {signal.Signals(-exitcode).name}"
            except ValueError:
                how = f"killed by signal {-exitcode}"
        else:
            how = f"exit status {exitcode}"
        super().__init__(f"its worker process died ({how}) before the run ended; the other runs went on, and running "
                         "the sweep again retries this one")


def _serve(connection) -> None:
    """A worker's loop: run each ``(fn, args)`` received and send back ``(True, result)`` or ``(False, error)``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the sweep's to handle
    while True:
        try:
            task = connection.recv()
        except EOFError:  # the sweep is gone
            return
        if task is None:
            return
        fn, args = task
        try:
            outcome = (True, fn(*args))
        except Exception as error:  # noqa: BLE001 - every failure of a task goes back to its future
            outcome = (False, error)
        try:
            connection.send(outcome)
        except Exception as error:  # noqa: BLE001 - an answer that does not pickle is told as text
            connection.send((False, RuntimeError(f"{type(error).__name__}: {error}")))


class ProcessPool:
    """``workers`` spawned worker processes, each running one task at a time.

    Parameters
    ----------
    workers : int
        Tasks that run at once.

    Notes
    -----
    ``submit(fn, *args)`` returns a :class:`concurrent.futures.Future` (``fn`` and ``args`` must
    pickle), which :func:`concurrent.futures.as_completed` waits on. A task whose worker dies
    fails with :class:`WorkerDied`; the others go on.
    """

    def __init__(self, workers: int):
        self._context = multiprocessing.get_context("spawn")
        self._tasks: queue.SimpleQueue = queue.SimpleQueue()
        self._stopping = threading.Event()
        self._lock = threading.Lock()
        self._processes: set = set()
        self._slots = [threading.Thread(target=self._slot, name=f"sweep-worker-{i}", daemon=True) for i in range(workers)]
        for slot in self._slots:
            slot.start()

    def submit(self, fn: Callable, *args: Any) -> Future:
        """Queue ``fn(*args)`` for the next free worker; its future."""
        future: Future = Future()
        self._tasks.put((future, fn, args))
        return future

    def shutdown(self, terminate: bool = False) -> None:
        """Let the workers finish their tasks and stop, or with ``terminate`` stop them now
        (SIGTERM; tasks not started are cancelled); returns once every worker has ended."""
        if terminate:
            self._stopping.set()
            with self._lock:
                running = list(self._processes)
            for process in running:
                process.terminate()
        for _ in self._slots:
            self._tasks.put(None)
        for slot in self._slots:
            slot.join()

    def _start(self):
        parent, child = self._context.Pipe()
        process = self._context.Process(target=_serve, args=(child,), daemon=True)
        process.start()
        child.close()
        with self._lock:
            self._processes.add(process)
            if self._stopping.is_set():  # started while shutdown(terminate=True) was taking its list
                process.terminate()
        return process, parent

    def _stop(self, process, connection) -> None:
        if process is None:
            return
        try:
            connection.send(None)
        except OSError:  # it is gone already
            pass
        process.join(timeout=10)
        if process.is_alive():
            process.terminate()
            process.join()
        connection.close()
        with self._lock:
            self._processes.discard(process)

    def _slot(self) -> None:
        """One worker's thread: hand it each task in turn, and replace it when it dies."""
        process = connection = None
        while True:
            item = self._tasks.get()
            if item is None:
                break
            future, fn, args = item
            if self._stopping.is_set():
                future.cancel()
                future.set_running_or_notify_cancel()  # only this tells as_completed() of the cancel
                continue
            if not future.set_running_or_notify_cancel():
                continue
            if process is None:
                process, connection = self._start()
            try:
                connection.send((fn, args))
            except Exception as error:  # noqa: BLE001 - a task that does not pickle fails alone
                future.set_exception(error)
                continue
            wait([connection, process.sentinel])
            try:
                ok, value = connection.recv()
            except (EOFError, OSError):  # the worker ended without an answer
                process.join()
                future.set_exception(WorkerDied(process.exitcode))
                with self._lock:
                    self._processes.discard(process)
                connection.close()
                process = connection = None
                continue
            if ok:
                future.set_result(value)
            else:
                future.set_exception(value)
        self._stop(process, connection)
