"""Hand the allocator's free heap back to the system now and then during a long pass.

A pass allocates and frees frame-sized arrays (0.2-1 MB at 640x360) from several threads all
the time. glibc's malloc raises its mmap threshold to the size of the largest block freed, so
those arrays come from its heap arenas, and the holes they leave are kept: over a 640x360
run the arenas held about 220 MiB free (a third of the resident memory) after 500 frames and
a little more every few hundred frames, while what the program held stayed flat
(``benchmarks/batch_memory.py`` prints both). ``malloc_trim(0)`` returns the free pages of
every arena to the system; the products do not depend on it. Elsewhere than glibc it does
nothing.
"""

from __future__ import annotations

import ctypes
import sys
from collections.abc import Callable

#: frames between two trims in a pass (one trim takes a few ms; a frame takes ~100 ms)
TRIM_EVERY_FRAMES = 100


def _find_trim() -> Callable[[int], int] | None:
    if not sys.platform.startswith("linux"):
        return None
    try:
        trim = ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError):  # not glibc (musl has none)
        return None
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    return trim


_TRIM = _find_trim()


def release_free_heap() -> bool:
    """Return the allocator's free heap pages to the system (glibc's ``malloc_trim(0)``).

    Returns:
        Whether a trim was made (False: not glibc).
    """
    if _TRIM is None:
        return False
    _TRIM(0)
    return True


def can_release() -> bool:
    """Whether :func:`release_free_heap` does anything here."""
    return _TRIM is not None
