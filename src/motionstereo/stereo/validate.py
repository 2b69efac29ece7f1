"""Left-right consistency check that separates occlusions from mismatches (Hirschmüller 2008)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from motionstereo.errors import InputError
from motionstereo.stereo._checks import check_range
from motionstereo.stereo.result import BORDER, MISMATCH, OCCLUDED

_OCC = int(OCCLUDED)
_MIS = int(MISMATCH)
_BOR = int(BORDER)


@nb.njit(cache=True, nogil=True)
def _lr_kernel(dl: np.ndarray, dr: np.ndarray, min_d: int, num_d: int, tol: float) -> np.ndarray:
    H, W = dl.shape
    flags = np.zeros((H, W), dtype=np.uint16)
    for y in range(H):
        for x in range(W):
            d = dl[y, x]
            if math.isnan(d):
                flags[y, x] = _MIS
                continue
            xr = math.floor(x - d + 0.5)
            if xr < 0 or xr >= W:
                flags[y, x] = _OCC | _BOR
                continue
            r = dr[y, xr]
            if not math.isnan(r) and abs(d - r) <= tol:
                continue
            # Hirschmüller: a mismatch when some disparity of the range is consistent with the
            # right image; an occlusion when no right pixel maps back to this one.
            consistent = False
            for k in range(num_d):
                dd = min_d + k
                xx = x - dd
                if xx < 0 or xx >= W:
                    continue
                rr = dr[y, xx]
                if not math.isnan(rr) and abs(rr - dd) <= tol:
                    consistent = True
                    break
            flags[y, x] = _MIS if consistent else _OCC
    return flags


def left_right_check(
    disparity_left: np.ndarray,
    disparity_right: np.ndarray,
    *,
    min_disparity: int,
    num_disparities: int,
    tolerance: float = 1.0,
) -> np.ndarray:
    """Flags of the pixels that fail the left-right consistency check.

    Left pixel ``x`` with disparity ``d`` is consistent when ``|d - dR(x - d)| <= tolerance``.
    A failing pixel is a MISMATCH when some disparity ``d'`` of the range satisfies
    ``|d' - dR(x - d')| <= tolerance`` (the pixel is visible but matched wrongly), otherwise
    OCCLUDED; pixels whose match falls outside the right image are OCCLUDED | BORDER.

    Args:
        disparity_left: ``(H, W)`` float32 left disparity, pixels (NaN = none: MISMATCH).
        disparity_right: ``(H, W)`` float32 right disparity, pixels (NaN = none).
        min_disparity, num_disparities: the searched range.
        tolerance: largest accepted difference, pixels.

    Returns:
        ``(H, W)`` uint16 bit-field with OCCLUDED, MISMATCH, BORDER (0 = consistent).
    """
    min_d, num_d = check_range(min_disparity, num_disparities)
    for name, arr in (("left disparity", disparity_left), ("right disparity", disparity_right)):
        if not isinstance(arr, np.ndarray) or arr.ndim != 2:
            raise InputError(f"{name} must be a 2-D array")
    if disparity_left.shape != disparity_right.shape:
        raise InputError(
            f"left and right disparity differ in size: {disparity_left.shape} vs "
            f"{disparity_right.shape}"
        )
    if not tolerance >= 0:
        raise InputError(f"left-right tolerance must be >= 0, got {tolerance}")
    return _lr_kernel(
        np.ascontiguousarray(disparity_left, dtype=np.float32),
        np.ascontiguousarray(disparity_right, dtype=np.float32),
        min_d,
        num_d,
        float(tolerance),
    )
