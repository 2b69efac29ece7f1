"""A batch worker's thread caps are in its environment before it imports numpy or OpenCV.

The worker's first import (``motionstereo.batch``) loads numpy, whose OpenBLAS sizes its
thread pool when it is loaded: a cap set by the worker's own code comes too late. These tests
read a real worker's start-up environment and count a spawned interpreter's OpenBLAS threads.
"""

from __future__ import annotations

import multiprocessing
import os
import runpy
import time
from pathlib import Path

import pytest

from motionstereo.batch.pool import ProcessPool, _thread_environment
from motionstereo.batch.tasks import THREAD_VARIABLES

LINUX_PROC = Path("/proc/self/environ").is_file()

#: run in a spawned interpreter: numpy first, then its OpenBLAS's thread count
_PROBE = """
import ctypes, glob, os
import numpy
libs = glob.glob(os.path.join(os.path.dirname(numpy.__file__), os.pardir, "numpy.libs",
                              "libscipy_openblas*.so"))
if libs:
    lib = ctypes.CDLL(libs[0])
    for name in ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads"):
        if hasattr(lib, name):
            open(OUT, "w").write(str(getattr(lib, name)()))
            break
"""


def _start_environment(pid: int) -> dict[str, str]:
    """The environment process ``pid`` was started with (Linux), once it runs the new
    interpreter (until then, /proc shows the environment its parent started with)."""
    deadline = time.monotonic() + 60.0
    while b"spawn_main" not in Path(f"/proc/{pid}/cmdline").read_bytes():
        assert time.monotonic() < deadline, "the worker did not start its interpreter"
        time.sleep(0.01)
    raw = Path(f"/proc/{pid}/environ").read_bytes().decode(errors="replace")
    return dict(entry.split("=", 1) for entry in raw.split("\0") if "=" in entry)


@pytest.mark.skipif(not LINUX_PROC, reason="reads /proc/<pid>/environ (Linux)")
def test_a_pool_worker_starts_with_its_thread_caps_and_the_parent_keeps_its_own() -> None:
    before = {name: os.environ.get(name) for name in THREAD_VARIABLES}
    pool = ProcessPool(1, threads=3)
    try:
        started_with = _start_environment(pool.pids[0])
    finally:
        pool.close()
    assert {name: started_with.get(name) for name in THREAD_VARIABLES} == dict.fromkeys(
        THREAD_VARIABLES, "3")
    assert {name: os.environ.get(name) for name in THREAD_VARIABLES} == before


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="one CPU: OpenBLAS uses one thread anyway")
def test_a_process_spawned_with_the_caps_loads_openblas_with_one_thread(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    script, out = tmp_path / "probe.py", tmp_path / "threads.txt"
    script.write_text(f"OUT = {str(out)!r}\n" + _PROBE)
    context = multiprocessing.get_context("spawn")

    def openblas_threads(capped: bool) -> int:
        out.unlink(missing_ok=True)
        process = context.Process(target=runpy.run_path, args=(str(script),),
                                  kwargs={"run_name": "probe"})
        if capped:
            with _thread_environment(1):
                process.start()
        else:
            process.start()
        process.join(timeout=120)
        assert process.exitcode == 0
        if not out.is_file():
            pytest.skip("numpy's OpenBLAS not found: nothing to count")
        return int(out.read_text())

    for name in THREAD_VARIABLES:  # an earlier test or the caller may have capped them
        monkeypatch.delenv(name, raising=False)
    assert openblas_threads(capped=False) >= 2  # the check can tell a cap from none
    assert openblas_threads(capped=True) == 1
