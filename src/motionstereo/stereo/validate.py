"""Left-right consistency check that separates occlusions from mismatches (Hirschmüller 2008)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from motionstereo.errors import InputError
from motionstereo.stereo._checks import check_range
from motionstereo.stereo.result import AMBIGUOUS, BORDER, MISMATCH, OCCLUDED

_OCC = int(OCCLUDED)
_MIS = int(MISMATCH)
_BOR = int(BORDER)
_AMB = int(AMBIGUOUS)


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


@nb.njit(cache=True, nogil=True)
def _occluder(flags: np.ndarray, dl: np.ndarray, y: int, x: int, reach: int) -> float:
    """Disparity of the first pixel right of ``x`` (within ``reach``) that no check failed."""
    W = flags.shape[1]
    for p in range(x, min(x + reach, W)):
        if flags[y, p] & (_OCC | _MIS) == 0 and not math.isnan(dl[y, p]):
            return dl[y, p]
    return np.nan


@nb.njit(cache=True, nogil=True)
def _holds_nearer(dl: np.ndarray, dr: np.ndarray, y: int, x: int, half: int, tol: float
                  ) -> bool:
    """Whether the counterpart window of left pixel ``x`` holds a right pixel more than
    ``tol`` nearer than ``x`` itself."""
    W = dl.shape[1]
    d = dl[y, x]
    c = math.floor(x - d + 0.5)
    for q in range(max(c - half, 0), min(c + half + 1, W)):
        r = dr[y, q]
        if not math.isnan(r) and r > d + tol:
            return True
    return False


@nb.njit(cache=True, nogil=True)
def _halo_kernel(
    flags: np.ndarray, dl: np.ndarray, dr: np.ndarray, half: int, tol: float, reach: int
) -> int:
    H, W = flags.shape
    added = 0
    min_run = int(2.0 * tol) + 1
    for y in range(H):
        x = 0
        while x < W:
            if flags[y, x] & _OCC == 0 or flags[y, x] & _BOR != 0:
                x += 1
                continue
            s = x
            while x < W and flags[y, x] & _OCC != 0:
                x += 1
            # the occluder is right of the run (x_right = x - d, nearer = larger d): the
            # background, and the halo, lie left of it
            # a real occluder hides a band as wide as its step (more than 2 tolerances): a
            # shorter run is the check's scatter on a steep slope, and has no halo
            if x - s < min_run:
                continue
            d_occ = _occluder(flags, dl, y, x, reach)
            if math.isnan(d_occ):
                continue
            p = s - 1
            n = 0
            while p >= 0 and n < reach:
                f = flags[y, p]
                if f & _OCC != 0:
                    break
                if f & _MIS == 0 and not math.isnan(dl[y, p]):
                    if not _holds_nearer(dl, dr, y, p, half, tol):
                        break
                flags[y, p] = (f | _OCC) & ~(_MIS | _AMB)
                added += 1
                p -= 1
                n += 1
    return added


def occlusion_halo(
    flags: np.ndarray,
    disparity_left: np.ndarray,
    disparity_right: np.ndarray,
    *,
    half_width_px: int,
    tolerance: float = 1.0,
) -> int:
    """Widen each occlusion of the left-right check over its background-side halo (in place).

    A window matcher reads the background just beyond an occluded band through a counterpart
    window that holds the occluder: its disparity ramps towards the occluder's, and since the
    other image's disparity ramps the same way there, the pair passes the left-right check
    (the foreground "fattening" at an occluding edge). With ``x_right = x - d`` and nearer
    points at larger ``d``, the left image's occlusions lie left of their occluders, so the
    halo lies left of each occluded run at least ``2 * tolerance + 1`` pixels long (shorter
    ones are the check's scatter on steep slopes) with a reliable pixel (the occluder) within
    reach on its right. A pixel left of the run whose counterpart window, of half-width
    ``half_width_px`` on the row, holds a right pixel more than ``tolerance`` nearer than the
    pixel itself is a halo pixel, and so is a mismatch between it and the run; the walk
    stops at the first pixel that is neither. (On a pyramid's steep face the check's
    scattered one-pixel occlusions would otherwise eat the face down to the belt.) Halo
    pixels become OCCLUDED (their MISMATCH and AMBIGUOUS bits cleared), so the fill takes the
    background behind them.

    Args:
        flags: ``(H, W)`` uint16 validity flags after the left-right check; changed in place.
        disparity_left: ``(H, W)`` float32 left disparity, pixels.
        disparity_right: ``(H, W)`` float32 right disparity, pixels.
        half_width_px: half-width of the matching window along the row, pixels (0 = off).
        tolerance: disparity step that counts as nearer, pixels.

    Returns:
        How many pixels were added to the occlusions.
    """
    if not isinstance(flags, np.ndarray) or flags.dtype != np.uint16 or flags.ndim != 2:
        raise InputError("flags must be a 2-D uint16 array")
    for name, arr in (("left disparity", disparity_left), ("right disparity", disparity_right)):
        if not isinstance(arr, np.ndarray) or arr.shape != flags.shape:
            raise InputError(f"{name} must be an array of the flags' shape {flags.shape}")
    if half_width_px < 0 or not tolerance >= 0:
        raise InputError(
            f"occlusion halo needs half_width_px >= 0 and tolerance >= 0, got {half_width_px}, "
            f"{tolerance}"
        )
    if half_width_px == 0:
        return 0
    return int(
        _halo_kernel(
            flags,
            np.ascontiguousarray(disparity_left, dtype=np.float32),
            np.ascontiguousarray(disparity_right, dtype=np.float32),
            int(half_width_px),
            float(tolerance),
            4 * int(half_width_px) + 4,
        )
    )
