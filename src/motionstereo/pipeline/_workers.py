"""Threads of the streaming pipeline: how many match pairs, and the frame read-ahead."""

from __future__ import annotations

import os
import queue
import threading
import warnings
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from types import TracebackType
from typing import Any, TypeVar

import numpy as np

from motionstereo.errors import InputError

T = TypeVar("T")
R = TypeVar("R")

#: default ceiling: the front end (decode, align, segment, belt motion) runs in one thread, so
#: more than two matching threads rarely pay; ask for more with ``workers=``
DEFAULT_MAX_WORKERS = 2


def available_cpus() -> int:
    """CPUs this process may run on (the affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - macOS, Windows
        return max(1, os.cpu_count() or 1)


def resolve_workers(workers: int | None) -> int:
    """The number of matching threads for a requested ``workers`` (None: automatic).

    Threads share the process, so they help only because the heavy kernels (numba with
    ``nogil``, OpenCV) release the GIL; numba's parallel kernels must then run on a
    thread-safe layer (OpenMP or TBB). Where only the workqueue layer exists, one thread is
    used whatever was asked, since concurrent calls into it abort the process.

    Raises:
        InputError: ``workers`` below 1.
    """
    if workers is not None and int(workers) < 1:
        raise InputError(f"workers must be >= 1, got {workers}")
    n = min(available_cpus(), DEFAULT_MAX_WORKERS) if workers is None else int(workers)
    if n > 1 and not _threadsafe_numba():
        return 1
    return n


def _threadsafe_numba() -> bool:
    """Whether numba's parallel kernels may be entered from several threads at once."""
    import numba  # not at the top: import motionstereo.batch (batch.executors) loads no numba

    try:
        return numba.threading_layer() != "workqueue"
    except ValueError:  # no parallel kernel has run yet: start the layer as the first would
        pass
    # numba's own launcher picks the layer in 0.05 s of CPU, where compiling a kernel to run
    # (a closure: never cached) took 1-1.5 s in every process that matched in threads (each
    # `motionstereo run`)
    launch = _numba_launcher(numba)
    with warnings.catch_warnings():
        # numba tells of each layer it passes over (an old TBB, say): not our concern
        warnings.simplefilter("ignore", numba.NumbaWarning)
        if launch is not None:
            launch()
        else:  # a numba without that launcher
            _run_a_parallel_kernel(numba)
    return numba.threading_layer() != "workqueue"


def _numba_launcher(numba: Any) -> Callable[[], None] | None:
    """numba's launcher of its threading layer (``numba.np.ufunc.parallel._launch_threads``,
    what every parallel kernel calls before it runs), or None where ``numba`` has none."""
    parallel = getattr(getattr(numba.np, "ufunc", None), "parallel", None)
    return getattr(parallel, "_launch_threads", None)


def _run_a_parallel_kernel(numba: Any) -> None:
    """Compile and run a parallel kernel of the ``numba`` module, which picks the layer."""

    @numba.njit(parallel=True)
    def _sum(a: np.ndarray) -> float:
        s = 0.0
        for i in numba.prange(a.shape[0]):
            s += a[i]
        return s

    _sum(np.zeros(2))


_DONE = object()


class _Failure:
    """An exception raised in the producer thread, handed to the consumer."""

    def __init__(self, error: BaseException) -> None:
        self.error = error


def run_ahead(items: Iterable[T], *, depth: int = 2) -> Iterator[T]:
    """Iterate ``items`` in a background thread, at most ``depth`` items ahead.

    The producer's work (decoding, aligning, segmenting the next frames) then overlaps the
    consumer's. Items come out in order; an exception raised while producing is raised here,
    at the item where it happened; closing this generator early stops the producer.

    Args:
        items: any iterable (it is iterated in the background thread only).
        depth: queue length, ``>= 1``.

    Yields:
        The items of ``items``.
    """
    if depth < 1:
        raise InputError(f"depth must be >= 1, got {depth}")
    slots: queue.Queue[Any] = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(item: Any) -> bool:
        while not stop.is_set():
            try:
                slots.put(item, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for item in items:
                if not put(item):
                    return
        except BaseException as error:  # handed over, raised in the consumer
            put(_Failure(error))
            return
        put(_DONE)

    thread = threading.Thread(target=produce, name="run-ahead", daemon=True)
    thread.start()
    try:
        while True:
            item = slots.get()
            if item is _DONE:
                return
            if isinstance(item, _Failure):
                raise item.error
            yield item
    finally:
        stop.set()
        thread.join()


def map_in_order(
    function: Callable[..., R], items: Iterable[tuple[Any, ...]], *, workers: int
) -> Iterator[R]:
    """``function(*item)`` for each item, in ``workers`` threads, results in item order.

    At most ``workers`` calls are in flight (memory stays bounded); with one worker
    everything runs in the calling thread. An exception is raised at its item; closing the
    generator early cancels the calls not yet started.

    Args:
        function: called as ``function(*item)``.
        items: argument tuples, consumed in the calling thread.
        workers: threads, ``>= 1``.
    """
    if workers < 1:
        raise InputError(f"workers must be >= 1, got {workers}")
    if workers == 1:
        for item in items:
            yield function(*item)
        return
    with ThreadPoolExecutor(workers, thread_name_prefix="match") as pool:
        pending: deque[Future[R]] = deque()
        try:
            for item in items:
                pending.append(pool.submit(function, *item))
                while len(pending) > workers:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        finally:
            for future in pending:
                future.cancel()


class BackgroundCalls:
    """Calls run one after another in a thread of their own, at most ``max_pending`` waiting.

    For writing products while the next pairs are made: the calls run in submission order,
    and an exception raised by one is raised by a later :meth:`submit` or on leaving the
    ``with`` block. Disabled, every call runs at once in the calling thread.

    Args:
        enabled: use the thread.
        max_pending: calls queued before :meth:`submit` waits for the oldest.
    """

    def __init__(self, *, enabled: bool, max_pending: int = 2) -> None:
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="write") if enabled else None
        self._pending: deque[Future[Any]] = deque()
        self.max_pending = int(max_pending)

    def submit(self, function: Callable[..., Any], *args: Any) -> None:
        """Run ``function(*args)`` (in the thread when enabled)."""
        if self._pool is None:
            function(*args)
            return
        self._pending.append(self._pool.submit(function, *args))
        while len(self._pending) > self.max_pending:
            self._pending.popleft().result()

    def __enter__(self) -> BackgroundCalls:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        try:
            if exc_type is None:
                while self._pending:
                    self._pending.popleft().result()
        finally:
            if self._pool is not None:
                self._pool.shutdown(wait=True, cancel_futures=True)
