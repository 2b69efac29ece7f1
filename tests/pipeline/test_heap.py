"""The free heap handed back during a pass: the holes of frame-sized arrays leave the RSS."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import motionstereo
from motionstereo.pipeline.heap import can_release

#: in a fresh interpreter: 200 frame-sized arrays made on the heap (as glibc does once its
#: mmap threshold has risen), all freed but the last (the heap's top stays in use, so only
#: the holes below it can go back), then the RSS before and after release_free_heap
_SCRIPT = textwrap.dedent("""
    import ctypes, os
    import numpy as np
    from motionstereo.pipeline.heap import release_free_heap
    M_MMAP_THRESHOLD = -3
    ctypes.CDLL(None).mallopt(M_MMAP_THRESHOLD, 32 << 20)
    page = os.sysconf("SC_PAGE_SIZE")
    def rss_mb():
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * page / 2**20
    frames = [np.ones((360, 640), np.float32) for _ in range(200)]  # 0.9 MB each, touched
    last = frames[-1]
    del frames
    before = rss_mb()
    assert release_free_heap()
    print(before, rss_mb(), float(last.sum()))
""")


@pytest.mark.skipif(not can_release(), reason="glibc's malloc_trim only")
def test_the_holes_of_freed_frames_go_back_to_the_system() -> None:
    src = str(Path(motionstereo.__file__).resolve().parents[1])  # this package, not another
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True,
                          check=False, timeout=120, env=env)
    assert done.returncode == 0, done.stderr
    before_mb, after_mb, total = (float(x) for x in done.stdout.split())
    assert total == 360 * 640  # the array kept in use is intact
    assert before_mb - after_mb > 120  # of the ~175 MB of holes
