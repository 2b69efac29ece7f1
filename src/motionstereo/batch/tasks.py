"""One unit of a batch's work (a clip, or a segment of one) and how a worker runs it.

:func:`run_task` is what every executor calls in its worker process: it limits the
process's thread pools to the task's share of the machine, resets the process's peak
resident memory, runs :func:`motionstereo.reconstruct` (the library call ``run`` makes)
into the task's folder and returns a small dict of what happened. Nothing here raises:
a failure is ``{"status": "failed", "reason": "..."}`` with the first line of the error
(the traceback goes to ``OUT/batch_error.txt``), so a bad clip never stops a batch.

This module imports only the standard library at import time: a spawned worker imports it
before it has set its thread limits.
"""

from __future__ import annotations

import os
import socket
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import motionstereo  # the package: the standard library only
from motionstereo.errors import InputError, describe_os_error, missing_extra

#: environment variables that size the thread pools of OpenMP, BLAS and numba at import
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                    "NUMEXPR_NUM_THREADS", "NUMBA_NUM_THREADS")
#: a task's traceback, beside its products
ERROR_FILE = "batch_error.txt"


@dataclass(frozen=True)
class Task:
    """What a worker runs.

    Attributes:
        key: unique within the batch: the clip id, or ``<clip id>/<segment>``.
        clip_id: the clip's id.
        clip, camera, belt: input paths (absolute).
        out: the run folder (absolute).
        settings: keyword settings of :func:`motionstereo.reconstruct` (a segment's
            ``start_frame``, ``stop_frame`` and ``lead_in_frames`` included).
        threads: the threads this task may use (matching threads, numba, OpenCV).
        report: write ``OUT/report.html`` after the run (as ``motionstereo run`` does).
        segment: the segment's index within its clip (None: the whole clip).
    """

    key: str
    clip_id: str
    clip: str
    camera: str
    belt: str
    out: str
    settings: dict[str, Any] = field(default_factory=dict)
    threads: int = 1
    report: bool = False
    segment: int | None = None


def limit_threads(threads: int) -> None:
    """Size this process's thread pools to ``threads`` (so several workers on one machine do
    not oversubscribe it): the environment for libraries not imported yet, and OpenCV's,
    numba's and (when loaded) PyTorch's pools now."""
    n = max(1, int(threads))
    for name in THREAD_VARIABLES:
        os.environ[name] = str(n)
    import cv2
    import numba

    cv2.setNumThreads(n)
    numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(n)


def reset_peak_rss() -> bool:
    """Reset this process's peak resident memory (Linux ``clear_refs``); False where the OS
    cannot (the peak then covers the process's life)."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        return False
    return True


def rss_mb(*, peak: bool = False) -> float | None:
    """This process's resident memory (or its peak since the last reset), MiB; None where
    it cannot be read."""
    key = "VmHWM:" if peak else "VmRSS:"
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(key):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    if peak:
        try:
            import resource

            kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
            return kib / 1024.0 if sys.platform != "darwin" else kib / 2**20
        except (ImportError, OSError):
            return None
    return None


def run_task(task: Task) -> dict[str, Any]:
    """Run one task in this process; never raises (but for KeyboardInterrupt).

    Args:
        task: what to run.

    Returns:
        ``status`` ("done" or "failed"), ``reason`` (one line, "" when done),
        ``duration_s``, ``pairs``, ``objects``, ``tracks``, ``peak_rss_mb``, ``host``,
        ``pid`` and ``key``.
    """
    t0 = time.perf_counter()
    result: dict[str, Any] = {"key": task.key, "status": "failed", "reason": "",
                              "pairs": 0, "objects": 0, "tracks": 0, "host": socket.gethostname(),
                              "pid": os.getpid(), "peak_rss_mb": None}
    reset = reset_peak_rss()
    out = Path(task.out)
    try:
        limit_threads(task.threads)
        # the clip's report.html only when asked (``--report``): reconstruct writes one by
        # default, which every clip of a batch wrote (twice with --report) since e5af40c
        rec = motionstereo.reconstruct(task.clip, camera=task.camera, belt=task.belt, out=out,
                                       workers=task.threads, report=task.report,
                                       **task.settings)
        result.update(status="done", pairs=int(rec.summary.get("pairs", 0)),
                      objects=int(rec.summary.get("objects_found", 0)),
                      tracks=_count_rows(out / "tracks.csv"))
        (out / ERROR_FILE).unlink(missing_ok=True)
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # a failed clip must not stop the batch
        result["reason"] = one_line_reason(exc)
        _write_traceback(out, exc)
    result["duration_s"] = time.perf_counter() - t0
    result["peak_rss_mb"] = rss_mb(peak=True)
    result["peak_rss_scope"] = "task" if reset else "process"
    return result


def one_line_reason(exc: BaseException) -> str:
    """The first line of an error, as batch.csv shows it."""
    if isinstance(exc, MemoryError):
        return "out of memory"
    advice = missing_extra(exc) if isinstance(exc, ImportError) else None
    if advice:
        return advice
    text = str(exc).strip().splitlines()
    first = text[0] if text else ""
    if isinstance(exc, InputError):
        return first or "bad input"
    if isinstance(exc, OSError):
        return describe_os_error(exc)
    return f"{type(exc).__name__}: {first}" if first else type(exc).__name__


def _write_traceback(out: Path, exc: BaseException) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / ERROR_FILE).write_text("".join(traceback.format_exception(exc)))
    except OSError:
        pass


def _count_rows(path: Path) -> int:
    try:
        with open(path) as fh:
            return max(0, sum(1 for _ in fh) - 1)
    except OSError:
        return 0
