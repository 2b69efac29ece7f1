"""A pool of worker processes that knows which process runs which task.

:class:`concurrent.futures.ProcessPoolExecutor` cannot say which task a dead worker was
running (one killed worker breaks the whole pool). Here each worker has its own pipe: it
says when it starts a task and sends the result when it ends; a worker that dies (SIGKILL,
the kernel's out-of-memory killer) is seen by its process sentinel, its task is reported as
``died`` and a fresh worker takes its place, so the other workers' clips go on.

Workers are started with ``spawn`` (no state copied from the parent) with their thread
variables (:data:`~motionstereo.batch.tasks.THREAD_VARIABLES`) already in the environment
the new interpreter starts with: the worker's first import (of this package, which loads
numpy and OpenCV) happens before any of its code runs, so setting them there would come too
late for OpenBLAS and OpenMP, which size their pools when loaded. Workers end when the batch
process ends, however it ends (Linux: the parent-death signal; elsewhere a watchdog thread
that sees the parent gone).
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any

from motionstereo.batch.tasks import THREAD_VARIABLES, Task, run_task


@dataclass
class PoolEvent:
    """Something a worker did.

    Attributes:
        kind: ``"started"``, ``"finished"`` or ``"died"``.
        key: the task's key.
        result: the task's result dict (``finished``).
        reason: why a worker died, in words (``died``).
        worker: the worker, e.g. ``"pid 1234"``.
    """

    kind: str
    key: str
    result: dict[str, Any] | None = None
    reason: str = ""
    worker: str = ""


#: held while a worker is started with its thread variables in this process's environment
_SPAWN_LOCK = threading.Lock()


@contextmanager
def _thread_environment(threads: int) -> Iterator[None]:
    """This process's environment with every thread variable set to ``threads``, for the
    time a worker is spawned (it inherits the environment as it is then); restored after."""
    with _SPAWN_LOCK:
        saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
        try:
            for name in THREAD_VARIABLES:
                os.environ[name] = str(max(1, threads))
            yield
        finally:
            for name, value in saved.items():
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value


def _worker_main(conn: Connection, threads: int, parent_pid: int) -> None:
    """A worker: run the tasks sent on ``conn`` until told to stop (None) or orphaned.

    Its thread variables came with its environment (:func:`_thread_environment`); they are
    set again here for a process started some other way.
    """
    for name in THREAD_VARIABLES:
        os.environ[name] = str(max(1, threads))
    _die_with_parent(parent_pid)

    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        conn.send(("started", task.key, os.getpid()))
        result = run_task(task)
        try:
            conn.send(("finished", task.key, result))
        except (BrokenPipeError, OSError):
            return


def _die_with_parent(parent_pid: int) -> None:
    """End this process when the batch process ends (so no orphan keeps a clip's lock)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, signal.SIGKILL)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent_pid:  # the parent ended before the signal was armed
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


@dataclass
class _Worker:
    process: Any
    conn: Connection
    task: Task | None = None


class ProcessPool:
    """``workers`` processes, each running one task at a time with ``threads`` threads.

    Args:
        workers: processes.
        threads: threads each task may use (see :func:`~motionstereo.batch.tasks.limit_threads`).

    Example:
        >>> pool = ProcessPool(2, threads=1)
        >>> pool.submit(task)
        >>> for event in pool.poll(1.0): ...
        >>> pool.close()
    """

    def __init__(self, workers: int, *, threads: int) -> None:
        if workers < 1 or threads < 1:
            raise ValueError("workers and threads must be >= 1")
        self.size = int(workers)
        self.threads = int(threads)
        self._context = multiprocessing.get_context("spawn")
        self._workers: list[_Worker] = []
        self._queue: deque[Task] = deque()
        self._closed = False
        for _ in range(self.size):
            self._workers.append(self._start())

    def _start(self) -> _Worker:
        parent, child = self._context.Pipe(duplex=True)
        process = self._context.Process(target=_worker_main, args=(child, self.threads,
                                                                   os.getpid()),
                                        name="motionstereo-batch-worker", daemon=True)
        with _thread_environment(self.threads):  # set before the worker imports anything
            process.start()
        child.close()
        return _Worker(process, parent)

    @property
    def pids(self) -> list[int]:
        """The worker processes' ids (for tests and monitoring)."""
        return [w.process.pid for w in self._workers if w.process.pid is not None]

    def busy_pids(self) -> dict[str, int]:
        """Task key -> pid of the worker running it."""
        return {w.task.key: w.process.pid for w in self._workers if w.task is not None}

    def submit(self, task: Task) -> None:
        """Queue a task; it starts when a worker is free."""
        self._queue.append(task)
        self._dispatch()

    @property
    def idle(self) -> int:
        """Workers with nothing to do (none queued for them either)."""
        return max(0, sum(1 for w in self._workers if w.task is None) - len(self._queue))

    def _dispatch(self) -> None:
        for worker in self._workers:
            if not self._queue:
                return
            if worker.task is None:
                task = self._queue.popleft()
                worker.task = task
                try:
                    worker.conn.send(task)
                except (BrokenPipeError, OSError):
                    worker.task = None
                    self._queue.appendleft(task)  # its death is seen by poll()

    def poll(self, timeout_s: float) -> list[PoolEvent]:
        """Wait up to ``timeout_s`` for what the workers did."""
        events: list[PoolEvent] = []
        waitables: list[Any] = []
        for w in self._workers:
            waitables += [w.conn, w.process.sentinel]
        ready = set(wait(waitables, timeout=timeout_s)) if waitables else set()
        for i, worker in enumerate(list(self._workers)):
            if worker.conn in ready:
                try:
                    while worker.conn.poll():
                        kind, key, payload = worker.conn.recv()
                        if kind == "started":
                            events.append(PoolEvent("started", key, worker=f"pid {payload}"))
                        else:
                            worker.task = None
                            events.append(PoolEvent("finished", key, result=payload,
                                                    worker=f"pid {worker.process.pid}"))
                except (EOFError, OSError):
                    pass  # the process is gone: its sentinel says so
            if worker.process.sentinel in ready or not worker.process.is_alive():
                worker.process.join(timeout=5)
                if worker.process.is_alive():
                    continue
                code = worker.process.exitcode
                if worker.task is not None:
                    events.append(PoolEvent("died", worker.task.key,
                                            reason=_death_reason(code),
                                            worker=f"pid {worker.process.pid}"))
                worker.conn.close()
                if not self._closed:
                    self._workers[i] = self._start()
        self._dispatch()
        return events

    def close(self) -> None:
        """Stop the workers (a running task is abandoned: its run resumes next time)."""
        self._closed = True
        for w in self._workers:
            try:
                w.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
        deadline = time.monotonic() + 5.0
        for w in self._workers:
            if w.task is not None:
                w.process.kill()
            w.process.join(timeout=max(0.1, deadline - time.monotonic()))
            if w.process.is_alive():
                w.process.kill()
                w.process.join(timeout=5)
            w.conn.close()
        self._workers = []


def _death_reason(code: int | None) -> str:
    """Why a worker process ended, in words."""
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        hint = " (killed, or out of memory?)" if -code == signal.SIGKILL else ""
        return f"the worker process running it died of {name}{hint}"
    return f"the worker process running it exited with code {code}"
